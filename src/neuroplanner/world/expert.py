"""The expert policy (thesis §4.2.1, Listing 4.2) and a plain step-by-step episode runner.

The expert turns a task into a list of moves, MOVE(cube, target), and at each step looks at the
state: holding a cube means place it at the current move's target; a cube already at its target
advances the move; otherwise pick the move's cube. A failed pick is simply retried and a failed
place leads to a re-pick, because the next decision is read off the world, not off a script.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuroplanner.world.domain import (
    DONE,
    Action,
    AttemptTracker,
    Domain,
    FailureModel,
    Pos,
    Primitive,
    State,
    Task,
    pick,
    place,
)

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
    """The expert drives the world until ``Done`` or ``max_steps``: the plain per-step loop."""
    expert = Expert(domain)
    expert.reset(task)
    state = task.initial_state
    tracker = AttemptTracker()
    ep = Episode(task, [], [], [], [])
    for t in range(max_steps):
        action = expert.act(state)
        ep.states.append(state)
        ep.actions.append(action)
        ep.moves.append(expert.move)
        if action.kind is Primitive.DONE:
            ep.failed.append(False)
            break
        att = tracker.next(t, action)
        fail = failures.fails(att, rng)
        tracker.record(att, fail)
        ep.failed.append(fail)
        state = domain.apply_failed(state, action, rng) if fail else domain.apply(state, action)
    return ep


def expected_length(failed: list[bool], actions: list[Action]) -> int:
    """6 + 1 + retries: a failed pick costs one more step, a failed place two (re-pick, place)."""
    extra = 0
    for a, f in zip(actions, failed, strict=True):
        if f:
            extra += 1 if a.kind is Primitive.PICK else 2
    return 7 + extra
