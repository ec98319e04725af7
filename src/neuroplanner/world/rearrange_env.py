"""``Rearrange``: N-cube tabletop rearrangement as a Gymnasium environment, and its expert as
a policy (:func:`neuroplanner.online.loop.run_episode` runs any policy through it under
failures and disturbances).

The task specification (every cube's goal and the buffer) is observed at reset only, as the
thesis's temporary cell is; later observations carry only the state (each cube's position or
``-1`` while held, and which cube the gripper holds). Nothing computed from the goal is ever
observed. The environment, not the policy, decides failures, disturbances and success.

Randomness, per episode: the task (when not given) is drawn from ``self.np_random``; then three
independent streams are spawned from it, one for failure draws, one for where failed places
drop, one for disturbances. So two policies that take the same actions see the same failures,
and a policy's choice of place target never shifts the next failure draw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import (
    DONE,
    Action,
    AttemptTracker,
    Domain,
    FailureModel,
    Primitive,
    State,
    Task,
    pick,
    place,
)
from neuroplanner.world.rearrange import (
    Disturbance,
    check_state,
    check_task,
    expert_action,
    random_task,
    solved,
    step_budget,
)

ENV_ID = "neuroplanner/Rearrange-v0"
HELD = -1.0  # a held cube's position, and any task field after the first observation


class RearrangeEnv(gym.Env):
    """Rearrange ``cubes`` cubes on a ``grid`` x ``grid`` table (or [0,1]^2 if ``continuous``).

    Observation (a dict): ``positions`` (N, 2), ``-1`` for a held cube; ``held`` (0 = hand
    empty, ``i + 1`` = cube ``i``); ``goals`` (N, 2) and ``buffer`` (2,), real at reset and
    ``-1`` afterwards. Action (a dict or an :class:`Action`): ``primitive`` (0 Pick, 1 Place,
    2 Done), ``cube`` for Pick, ``target`` for Place. Reward 1 when ``Done`` is emitted in a
    solved state, else 0. Per step a primitive fails with probability ``p`` (a failed pick
    changes nothing; a failed place drops the cube on a random free cell other than the
    target); then with probability ``q`` a table cube is moved to a random free cell.
    An inapplicable action changes nothing and is reported in ``info["inapplicable"]``.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 2}

    def __init__(
        self,
        cubes: int = 4,
        grid: int = 10,
        p: float = 0.0,
        q: float = 0.0,
        continuous: bool = False,
        max_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if cubes < 1:
            raise NeuroplannerError(f"a rearrangement needs at least one cube, got {cubes}")
        self.domain = Domain(grid, continuous)
        if not continuous and cubes > grid**2 - 1:
            raise NeuroplannerError(
                f"{cubes} cubes do not fit a {grid}x{grid} grid with a free buffer: "
                f"use at most {grid**2 - 1}"
            )
        self.n_cubes = cubes
        self.default_failures = FailureModel(p)
        self.default_disturbance = Disturbance(q)
        self.max_steps = max_steps if max_steps is not None else step_budget(cubes)
        if self.max_steps < 1:
            raise NeuroplannerError(f"step budget must be at least 1, got {self.max_steps}")
        self.render_mode = render_mode
        hi = 1.0 if continuous else float(grid - 1)
        xy = spaces.Box(HELD, hi, (cubes, 2), np.float32)
        self.observation_space = spaces.Dict(
            {
                "positions": xy,
                "held": spaces.Discrete(cubes + 1),
                "goals": spaces.Box(HELD, hi, (cubes, 2), np.float32),
                "buffer": spaces.Box(HELD, hi, (2,), np.float32),
            }
        )
        target = (
            spaces.Box(0.0, 1.0, (2,), np.float32)
            if continuous
            else spaces.MultiDiscrete([grid, grid])
        )
        self.action_space = spaces.Dict(
            {"primitive": spaces.Discrete(3), "cube": spaces.Discrete(cubes), "target": target}
        )
        self.task: Task | None = None
        self.state = State(tuple(None for _ in range(cubes)), None)

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict]:
        """Options: ``task`` (a :class:`Task` of this env's size), ``state`` (a legal start
        state other than the task's), ``p`` / ``failures`` (a :class:`FailureModel`), ``q`` /
        ``disturbance`` (a :class:`Disturbance`)."""
        super().reset(seed=seed)
        options = options or {}
        task = options.get("task") or random_task(self.domain, self.n_cubes, self.np_random)
        if task.n_cubes != self.n_cubes:
            raise NeuroplannerError(
                f"the task has {task.n_cubes} cubes but this env was made for {self.n_cubes}: "
                "make the env with cubes=N"
            )
        check_task(self.domain, task)
        self.task = task
        self.failures = options.get("failures") or FailureModel(
            options.get("p", self.default_failures.p)
        )
        self.disturbance = options.get("disturbance") or Disturbance(
            options.get("q", self.default_disturbance.q)
        )
        seeds = self.np_random.integers(0, 2**63, size=3)
        self.fail_rng, self.drop_rng, self.disturb_rng = (np.random.default_rng(s) for s in seeds)
        self.state = options.get("state") or task.initial_state
        check_state(self.domain, task, self.state)
        self.tracker = AttemptTracker()
        self.t = 0
        return self._obs(first=True), {"solved": solved(self.domain, task, self.state)}

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict]:
        assert self.task is not None, "call reset() first"
        act = self.to_action(action)
        if self.domain.continuous and act.target is not None:  # keep every position a float32,
            act = place(*(float(v) for v in np.asarray(act.target, np.float32)))  # as observed
        info: dict[str, Any] = {
            "action": act,
            "failed": False,
            "inapplicable": None,
            "disturbed": None,
        }
        terminated = act.kind is Primitive.DONE
        if not terminated:
            self._attempt(act, info)
            before = self.state
            self.state = self.disturbance.apply(self.domain, self.state, self.disturb_rng)
            if self.state is not before:
                info["disturbed"] = next(
                    i
                    for i, (a, b) in enumerate(
                        zip(before.positions, self.state.positions, strict=True)
                    )
                    if a != b
                )
        self.t += 1
        info["solved"] = solved(self.domain, self.task, self.state)
        reward = 1.0 if terminated and info["solved"] else 0.0
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(first=False), reward, terminated, truncated, info

    def _attempt(self, act: Action, info: dict[str, Any]) -> None:
        if (why := self.domain.inapplicable(self.state, act)) is not None:
            info["inapplicable"] = why
            return
        att = self.tracker.next(self.t, act)
        fail = self.failures.fails(att, self.fail_rng)
        self.tracker.record(att, fail)
        info["failed"] = fail
        if fail:
            self.state = self.domain.apply_failed(self.state, act, self.drop_rng)
        else:
            self.state = self.domain.apply(self.state, act)

    def render(self) -> str | np.ndarray | None:
        from neuroplanner.world.render import board, rearrange_frame

        if self.task is None:
            return None
        if self.render_mode == "ansi":
            return board(self.domain, self.state, self.task.temp)
        if self.render_mode == "rgb_array":
            return rearrange_frame(self.domain, self.task, self.state, caption=f"step {self.t}")
        return None

    # --- helpers ---------------------------------------------------------------------------------
    def _obs(self, first: bool) -> dict[str, Any]:
        assert self.task is not None
        return observation(self.state, self.task if first else None)

    def to_action(self, action: Any) -> Action:
        """Accept an :class:`Action` or the action space's dict."""
        return to_action(action, self.domain.continuous)


def observation(state: State, task: Task | None = None) -> dict[str, Any]:
    """The observation dict of ``state``; the task fields are real only if ``task`` is given."""
    n = len(state.positions)
    pos = np.array([p if p is not None else (HELD, HELD) for p in state.positions], np.float32)
    goals = np.full((n, 2), HELD, np.float32)
    buffer = np.full(2, HELD, np.float32)
    if task is not None:
        goals[:] = np.asarray(task.goal, np.float32)
        buffer[:] = np.asarray(task.temp, np.float32)
    held = 0 if state.held is None else state.held + 1
    return {"positions": pos, "held": held, "goals": goals, "buffer": buffer}


def state_of(obs: dict[str, Any]) -> State:
    """The world state an observation carries (positions and gripper)."""
    held = int(obs["held"]) - 1
    pos = tuple(
        None if i == held else (float(x), float(y))
        for i, (x, y) in enumerate(np.asarray(obs["positions"]))
    )
    return State(pos, None if held < 0 else held)


def task_of(obs: dict[str, Any]) -> Task:
    """The task a first observation specifies. Its start is that observation's state; a cube
    held in it (an episode reset from a given state) gets its goal as a placeholder start."""
    if float(np.asarray(obs["buffer"])[0]) == HELD:
        raise NeuroplannerError("only the first observation of an episode carries the task")
    st = state_of(obs)
    goal = tuple((float(x), float(y)) for x, y in np.asarray(obs["goals"]))
    bx, by = (float(v) for v in np.asarray(obs["buffer"]))
    start = tuple(p if p is not None else goal[i] for i, p in enumerate(st.positions))
    return Task(start=start, goal=goal, temp=(bx, by))


def to_action(action: Any, continuous: bool = False) -> Action:
    """An :class:`Action` from itself or from the action space's dict."""
    if isinstance(action, Action):
        return action
    try:
        kind = int(action["primitive"])
        if kind == Primitive.PICK:
            return pick(int(action["cube"]))
        if kind == Primitive.PLACE:
            tx, ty = (float(v) for v in np.asarray(action["target"]).reshape(2))
            return place(tx, ty)
    except (KeyError, TypeError, ValueError) as e:
        raise NeuroplannerError(f"not a Rearrange action: {action!r} ({e})") from None
    if kind == Primitive.DONE:
        return DONE
    raise NeuroplannerError(f"primitive class {kind} out of range 0..2")


# --- the expert as a policy (the scalar loop is neuroplanner.online.loop.run_episode) ------
@dataclass
class ExpertPolicy:
    """The optimal expert as a policy (it reads the task at reset, like every policy)."""

    domain: Domain
    name: str = "expert"
    task: Task | None = None

    def reset(self, task: Task) -> None:
        self.task = task

    def act(self, state: State) -> Action:
        assert self.task is not None, "call reset(task) first"
        return expert_action(self.domain, self.task, state)
