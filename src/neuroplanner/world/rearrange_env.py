"""``Rearrange``: N-cube tabletop rearrangement as a Gymnasium environment, and its expert as
a policy (:func:`neuroplanner.online.loop.run_episode` runs any policy through it under
failures and disturbances).

The task specification (every cube's goal and the buffer) is observed at reset only, as the
thesis's temporary cell is; later observations carry only the state (each cube's position or
``-1`` while held, and which cube the gripper holds: its index, ``-1`` when the hand is empty,
the same convention as a :class:`State`'s ``held``, where ``None`` is the empty hand). Nothing
computed from the goal is ever observed (:mod:`neuroplanner.world.wrappers` adds the task to
every observation for a memoryless RL policy, as an option). :func:`read_state` is the one
check of an observation in this world: the planners call it in ``act`` and ``act_batch``.
The environment, not the policy, decides failures, disturbances and success.

Randomness, per episode: the task (when not given) is drawn from ``self.np_random``; then three
independent streams are spawned from it, one for failure draws, one for where failed places
drop, one for disturbances. So two policies that take the same actions see the same failures,
and a policy's choice of place target never shifts the next failure draw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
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
    Pos,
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
NO_CUBE = -1  # ``held`` with an empty hand; ``info["disturbed"]`` when no cube was moved


# --- the checks of a rearrangement condition (grid or continuous), as user errors ----------
def check_condition(n_cubes: int, p: float, q: float, episodes: int) -> None:
    """What a cell of any rearrangement table (grid or continuous) must hold, as user errors."""
    if not 0.0 <= p < 1.0 or not 0.0 <= q < 1.0:
        raise NeuroplannerError(f"p {p} and q {q} must lie in [0, 1)")
    if n_cubes < 1:
        raise NeuroplannerError(f"a rearrangement needs at least one cube, got {n_cubes}")
    if episodes < 1:
        raise NeuroplannerError(f"episodes must be at least 1, got {episodes}")


def check_settings(cubes: int, grid: int, p: float, q: float, max_steps: int | None) -> None:
    """What a grid rearrangement's settings must hold, as user errors."""
    if not 0.0 <= p < 1.0 or not 0.0 <= q < 1.0:
        raise NeuroplannerError(f"p {p} and q {q} must lie in [0, 1)")
    if cubes < 1:
        raise NeuroplannerError(f"a rearrangement needs at least one cube, got {cubes}")
    if max_steps is not None and not 1 <= max_steps <= 1_000_000:
        raise NeuroplannerError(f"--budget must be in 1..1000000, got {max_steps}")
    if cubes > grid**2 - 1:
        raise NeuroplannerError(f"{cubes} cubes do not fit a {grid}x{grid} grid with a buffer")


class RearrangeEnv(gym.Env):
    """Rearrange ``cubes`` cubes on a ``grid`` x ``grid`` table (or [0,1]^2 if ``continuous``).

    Observation (a dict): ``positions`` (N, 2), ``-1`` for a held cube; ``held`` (the held
    cube's index, ``-1`` = hand empty); ``goals`` (N, 2) and ``buffer`` (2,), real at reset
    and ``-1`` afterwards. Action (a dict or an :class:`Action`): ``primitive`` (0 Pick, 1 Place,
    2 Done), ``cube`` for Pick, ``target`` for Place. Reward 1 when ``Done`` is emitted in a
    solved state, else 0. Per step a primitive fails with probability ``p`` (a failed pick
    changes nothing; a failed place drops the cube on a random free cell other than the
    target); then with probability ``q`` a table cube is moved to a random free cell.
    An inapplicable action changes nothing and is reported in ``info["inapplicable"]``.
    ``info`` keys have one type at every step: ``failed``, ``solved``, ``is_success`` bools,
    ``disturbed`` the moved cube or ``-1``, ``inapplicable`` a reason or None.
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
        _integer(cubes, "cubes")
        if cubes < 1:
            raise NeuroplannerError(f"a rearrangement needs at least one cube, got {cubes}")
        if max_steps is not None:
            _integer(max_steps, "max_steps")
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
                "held": spaces.Discrete(cubes + 1, start=NO_CUBE),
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
        options = dict(options or {})
        unknown = set(options) - {"task", "state", "p", "failures", "q", "disturbance"}
        if unknown:
            raise NeuroplannerError(
                f"unknown reset options {sorted(map(str, unknown))}: use task, state, p, "
                "failures, q, disturbance"
            )
        task = options.get("task")
        if task is None:
            task = random_task(self.domain, self.n_cubes, self.np_random)
        elif isinstance(task, Task) and task.n_cubes != self.n_cubes:
            raise NeuroplannerError(
                f"the task has {task.n_cubes} cubes but this env was made for {self.n_cubes}: "
                "make the env with cubes=N"
            )
        check_task(self.domain, task)
        self.failures = _option(options, "failures", FailureModel, "p", self.default_failures.p)
        self.disturbance = _option(
            options, "disturbance", Disturbance, "q", self.default_disturbance.q
        )
        state = options.get("state")
        state = task.initial_state if state is None else read_state(self.domain, task, state)
        self.task = task
        seeds = self.np_random.integers(0, 2**63, size=3)
        self.fail_rng, self.drop_rng, self.disturb_rng = (np.random.default_rng(s) for s in seeds)
        self.state = state
        self.tracker = AttemptTracker()
        self.t = 0
        return self._obs(first=True), {
            "solved": solved(self.domain, task, self.state),
            "is_success": False,
        }

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict]:
        if self.task is None:
            raise NeuroplannerError("call reset() before step()")
        act = self.to_action(action)
        if self.domain.continuous and act.target is not None:  # keep every position a float32,
            act = place(*(float(v) for v in np.asarray(act.target, np.float32)))  # as observed
        info: dict[str, Any] = {
            "action": act,
            "failed": False,
            "inapplicable": None,
            "disturbed": NO_CUBE,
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
        info["is_success"] = bool(terminated and info["solved"])
        reward = 1.0 if info["is_success"] else 0.0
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

    @staticmethod
    def tally(extras: dict[str, float], info: dict[str, Any]) -> None:
        """Add one step's counts to the harness's record: failed and inapplicable primitives,
        disturbances."""
        moved = info["disturbed"]
        extras["failures"] = extras.get("failures", 0) + bool(info["failed"])
        extras["inapplicable"] = extras.get("inapplicable", 0) + (info["inapplicable"] is not None)
        extras["disturbances"] = extras.get("disturbances", 0) + (moved is not None and moved >= 0)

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
        """Accept an :class:`Action` or the action space's dict (checked: a cube index that
        exists, a target that is a pair of finite numbers)."""
        return check_action(to_action(action, self.domain.continuous), self.n_cubes)


def _integer(v: object, what: str) -> int:
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
        raise NeuroplannerError(f"{what} must be an integer, got {v!r}")
    return int(v)


def _option(options: dict[str, Any], key: str, kind: type, short: str, default: float) -> Any:
    """``options[key]`` (an instance of ``kind``), else ``kind(options[short])``, else the
    env's default (a failure model from ``p``, a disturbance from ``q``)."""
    v = options.get(key)
    if v is not None:
        if not isinstance(v, kind):
            raise NeuroplannerError(f"reset option {key} must be a {kind.__name__}, got {v!r}")
        return v
    return kind(options.get(short, default))


def check_action(act: Action, n_cubes: int) -> Action:
    """``act`` if its arguments have the right types (what :meth:`Domain.inapplicable` can
    judge), else one :class:`NeuroplannerError` line: a Pick names a cube ``0..N-1``, a Place
    a pair of finite numbers (whether it is on the table is a precondition, not a type)."""
    if not isinstance(act, Action) or not isinstance(act.kind, Primitive):
        raise NeuroplannerError(f"not an action: {act!r}")
    if act.kind is Primitive.PICK:
        c = act.cube
        if isinstance(c, bool | np.bool_) or not isinstance(c, int | np.integer):
            raise NeuroplannerError(f"Pick takes a cube index 0..{n_cubes - 1}, got {c!r}")
    if act.kind is Primitive.PLACE:
        t = act.target
        ok = isinstance(t, tuple | list | np.ndarray) and len(t) == 2
        if not ok or not all(
            isinstance(v, Real) and not isinstance(v, bool | np.bool_) and math.isfinite(v)
            for v in t  # type: ignore[union-attr]
        ):
            raise NeuroplannerError(f"Place takes a pair of finite numbers (x, y), got {t!r}")
    return act


def observation(state: State, task: Task | None = None) -> dict[str, Any]:
    """The observation dict of ``state``; the task fields are real only if ``task`` is given."""
    n = len(state.positions)
    pos = np.array([p if p is not None else (HELD, HELD) for p in state.positions], np.float32)
    goals = np.full((n, 2), HELD, np.float32)
    buffer = np.full(2, HELD, np.float32)
    if task is not None:
        goals[:] = np.asarray(task.goal, np.float32)
        buffer[:] = np.asarray(task.temp, np.float32)
    held = NO_CUBE if state.held is None else state.held
    return {"positions": pos, "held": held, "goals": goals, "buffer": buffer}


def state_of(obs: Mapping[str, Any]) -> State:
    """The world state an observation carries (positions and gripper), unchecked: see
    :func:`read_state` for the check against a task."""
    held = int(obs["held"])
    pos = tuple(
        None if i == held else (float(x), float(y))
        for i, (x, y) in enumerate(np.asarray(obs["positions"]))
    )
    return State(pos, None if held < 0 else held)


KEYS = ("positions", "held", "goals", "buffer")


def read_state(domain: Domain, task: Task, observation: Any) -> State:
    """The :class:`State` an observation of ``task`` shows, or one :class:`NeuroplannerError`
    line naming the rule it breaks: the one observation check of the rearrangement world (the
    env's ``reset(options={"state": ...})``, the planners' ``act`` and ``act_batch``).

    Accepted, for the task's N cubes: a :class:`State`; the env's own observation dict as is
    (``positions`` (N, 2) with ``(-1, -1)`` for the held cube, ``held`` the cube index or
    ``-1``; ``goals`` and ``buffer``, if given, either ``-1`` or the task's own); the same with
    ``None`` for the held cube's position and ``held=None``; for N <= 26 ``{"A": (3, 4),
    "B": None, "held": "B"}``. The rules: every position a pair of finite numbers on the table
    (no bools, no strings), no two cubes on one cell, exactly the held cube without a position.
    """
    n = task.n_cubes
    if isinstance(observation, State):  # already the world's form: the rules alone
        check_state(domain, task, observation)
        return observation
    if isinstance(observation, Mapping):
        raw_pos, held = _dict_fields(domain, task, observation)
    else:
        raise NeuroplannerError(
            f"an observation is a State or a dict, got {type(observation).__name__}"
        )
    held = _held_index(held, n)
    positions = _positions(raw_pos, n)
    state = State(positions, held)
    check_state(domain, task, state)
    return state


def _dict_fields(domain: Domain, task: Task, d: Mapping[str, Any]) -> tuple[Any, Any]:
    n = task.n_cubes
    if "positions" in d:
        unknown = set(d) - set(KEYS)
        if unknown:
            raise NeuroplannerError(
                f"unknown observation keys {sorted(map(str, unknown))}: use {list(KEYS)}"
            )
        if "goals" in d or "buffer" in d:
            _check_shown_task(domain, task, d)
        return d["positions"], d.get("held")
    from neuroplanner.world.domain import CUBE_NAMES

    if n > len(CUBE_NAMES):
        raise NeuroplannerError(f"name {n} cubes by index: {{'positions': [...], 'held': i}}")
    names = CUBE_NAMES[:n]
    unknown = set(d) - set(names) - {"held"}
    if unknown:
        raise NeuroplannerError(
            f"unknown observation keys {sorted(map(str, unknown))}: use {list(names)} and held, "
            f"or {list(KEYS)}"
        )
    missing = [c for c in names if c not in d]
    if missing:
        raise NeuroplannerError(f"observation lacks cube {missing[0]}")
    held = d.get("held")
    if held is not None and (not isinstance(held, str) or held not in names):
        raise NeuroplannerError(f"held must be one of {list(names)} or None, got {held!r}")
    return [d[c] for c in names], None if held is None else names.index(held)


def _check_shown_task(domain: Domain, task: Task, d: Mapping[str, Any]) -> None:
    """``goals`` and ``buffer`` of an env observation: all ``-1`` (after the first step) or
    the task's own (the first observation); anything else is another task."""
    n = task.n_cubes
    try:
        goals = np.asarray(d.get("goals", np.full((n, 2), HELD)), dtype=np.float64)
        buffer = np.asarray(d.get("buffer", np.full(2, HELD)), dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise NeuroplannerError(f"observation goals and buffer must be numbers: {e}") from None
    if goals.shape != (n, 2) or buffer.shape != (2,):
        raise NeuroplannerError(
            f"observation goals of shape {goals.shape} and buffer {buffer.shape}: expected "
            f"({n}, 2) and (2,)"
        )
    if (goals == HELD).all() and (buffer == HELD).all():
        return
    want_g = np.asarray(task.goal, np.float32).astype(np.float64)
    want_b = np.asarray(task.temp, np.float32).astype(np.float64)
    if not (np.array_equal(goals, want_g) and np.array_equal(buffer, want_b)):
        raise NeuroplannerError(
            "the observation shows another task than the one given at reset(task): "
            "reset the planner with this episode's task"
        )


def _held_index(held: Any, n: int) -> int | None:
    if held is None:
        return None
    if isinstance(held, np.ndarray) and held.shape == () and held.dtype.kind in "iu":
        held = held.item()
    if isinstance(held, bool | np.bool_) or not isinstance(held, int | np.integer):
        raise NeuroplannerError(f"held must be a cube index 0..{n - 1}, -1 or None, got {held!r}")
    if not -1 <= held < n:
        raise NeuroplannerError(f"held cube {held} does not exist: use 0..{n - 1}, -1 or None")
    return None if held == NO_CUBE else int(held)


def _positions(raw: Any, n: int) -> tuple[Pos | None, ...]:
    """One entry per cube: ``None`` or ``(-1, -1)`` for the held cube, else the pair as is
    (:func:`~neuroplanner.world.rearrange.check_state` then checks each on the table)."""
    if isinstance(raw, np.ndarray):
        if raw.dtype.kind not in "iuf" or raw.shape != (n, 2):
            raise NeuroplannerError(
                f"positions must be an ({n}, 2) array of numbers, got {raw.dtype} {raw.shape}"
            )
        return tuple(None if x == HELD and y == HELD else (x, y) for x, y in raw.tolist())
    if isinstance(raw, str | bytes) or not isinstance(raw, Sequence):
        raise NeuroplannerError(f"positions must be a sequence of {n} (x, y) pairs, got {raw!r}")
    if len(raw) != n:
        raise NeuroplannerError(f"the observation has {len(raw)} cubes, the task {n}")
    out: list[Pos | None] = []
    for p in raw:
        if isinstance(p, Sequence | np.ndarray) and not isinstance(p, str | bytes) and len(p) == 2:
            x, y = p[0], p[1]
            if (
                all(isinstance(v, Real) and not isinstance(v, bool | np.bool_) for v in (x, y))
                and x == HELD
                and y == HELD
            ):
                out.append(None)
                continue
        out.append(p)
    return tuple(out)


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
