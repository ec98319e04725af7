"""The expert policy (thesis §4.2.1, Listing 4.2) and its episodes in the swap world.

The expert turns a task into a list of moves, MOVE(cube, target), and at each step looks at the
state: holding a cube means place it at the current move's target; a cube already at its target
advances the move; otherwise pick the move's cube. A failed pick is simply retried and a failed
place leads to a re-pick, because the next decision is read off the world, not off a script.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from neuroplanner.world.domain import (
    DONE,
    Action,
    Domain,
    FailureModel,
    Pos,
    Primitive,
    State,
    Task,
    pick,
    place,
)
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.harness import run_episode

Move = tuple[int, Pos]  # (cube, target)


def plan_moves(task: Task, domain: Domain) -> list[Move]:
    """Moves that realise the goal arrangement, breaking cycles through ``task.temp``."""
    pos = list(task.start)
    todo = {i for i in range(task.n_cubes) if not domain.collide(pos[i], task.goal[i])}
    moves: list[Move] = []
    while todo:
        for i in sorted(todo):
            goal = task.goal[i]
            if not any(domain.collide(goal, pos[j]) for j in range(len(pos)) if j != i):
                moves.append((i, goal))
                pos[i] = goal
                todo.discard(i)
                break
        else:  # every goal is occupied: a cycle; park its first cube on the temporary cell
            i = min(todo)
            moves.append((i, task.temp))
            pos[i] = task.temp
    return moves


@dataclass
class Expert:
    """Stateful expert: ``reset(task)``, then ``act(state)`` each step; ``move`` = MOVE index."""

    domain: Domain
    moves: list[Move] = field(default_factory=list)
    move: int = 0
    name: str = "expert"

    def reset(self, task: Task) -> None:
        self.moves = plan_moves(task, self.domain)
        self.move = 0

    def act(self, state: State) -> Action:
        while self.move < len(self.moves):
            cube, target = self.moves[self.move]
            if state.held is not None:
                return place(*target)
            here = state.positions[cube]
            if here is not None and self.domain.collide(here, target):
                self.move += 1
                continue
            return pick(cube)
        return DONE


@dataclass
class Episode:
    """One rollout: ``states[t]`` is observed before ``actions[t]``; ``failed[t]`` its outcome."""

    task: Task
    states: list[State]
    actions: list[Action]
    failed: list[bool]
    moves: list[int]

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def finished(self) -> bool:
        return bool(self.actions) and self.actions[-1].kind is Primitive.DONE


def run_expert(
    domain: Domain,
    task: Task,
    failures: FailureModel,
    rng: np.random.Generator,
    max_steps: int = 10_000,
) -> Episode:
    """The expert drives the swap world (``task`` of two cubes) until ``Done`` or
    ``max_steps``: the harness's scalar loop (:func:`neuroplanner.world.harness.run_episode`)
    on :class:`~neuroplanner.world.env.CubeSwap`, its failures and dropped cubes drawn from
    ``rng`` (the collector's one stream, passed as the reset option ``rng``), the record read
    as an :class:`Episode`."""
    env = CubeSwap(domain.grid, domain.continuous, max_steps=max_steps)
    expert = _Counting(Expert(env.domain))
    options = {"failures": failures, "rng": rng}
    rec = run_episode(env, expert, None, task=task, options=options, view=_state, keep=True)
    n = len(rec.actions)
    failed = [bool(i["failed"]) for i in rec.infos]
    return Episode(rec.task, rec.states[:n], rec.actions, failed, expert.moves)


@dataclass
class _Counting:
    """The expert, noting its MOVE index after every decision (an :class:`Episode`'s
    ``moves``)."""

    expert: Expert
    name: str = "expert"
    moves: list[int] = field(default_factory=list)

    def reset(self, task: Task) -> None:
        self.expert.reset(task)
        self.moves = []

    def act(self, state: State) -> Action:
        action = self.expert.act(state)
        self.moves.append(self.expert.move)
        return action


def _state(env: gym.Env, obs: Any, info: Any) -> State:
    """What the expert decides from: the world's state (the observation is its encoding)."""
    return env.unwrapped.state  # type: ignore[attr-defined]


def expected_length(failed: list[bool], actions: list[Action]) -> int:
    """6 + 1 + retries: a failed pick costs one more step, a failed place two (re-pick, place)."""
    extra = 0
    for a, f in zip(actions, failed, strict=True):
        if f:
            extra += 1 if a.kind is Primitive.PICK else 2
    return 7 + extra
