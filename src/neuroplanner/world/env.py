"""``CubeSwap``: the swap world as a Gymnasium environment, with failure injection.

The observation is the thesis's compact vector (cube coordinates, gripper bit, the temporary
cell at reset only); the action is a primitive class plus a target cell. The environment, not
the planner, decides whether a primitive failed and whether the task is solved.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import (
    Action,
    AttemptTracker,
    Domain,
    FailureModel,
    Primitive,
    State,
    Task,
    random_swap_task,
)
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.observation import check_row
from neuroplanner.world.rearrange import check_task
from neuroplanner.world.rearrange_env import check_action
from neuroplanner.world.render import board, frame


class ActionSpace(spaces.Dict):
    """The action space's dict (``primitive`` class, ``target`` cell) that also contains the
    :class:`Action` objects :meth:`CubeSwap.step` accepts (what ``Planner.act`` returns), so
    that ``env.action_space.contains(planner.act(obs))`` holds for a valid action."""

    def __init__(self, encoding: Encoding, target: spaces.Space) -> None:
        super().__init__({"primitive": spaces.Discrete(encoding.n_actions), "target": target})
        self.encoding = encoding

    def contains(self, x: Any) -> bool:
        if isinstance(x, Action):
            return self.as_dict(x) is not None and super().contains(self.as_dict(x))
        return super().contains(x)

    def as_dict(self, action: Action) -> dict[str, Any] | None:
        """The space's dict form of ``action`` (None when a cube index is out of range)."""
        enc = self.encoding
        if action.kind is Primitive.PICK and not 0 <= int(action.cube or 0) < enc.n_cubes:
            return None
        target = action.target if action.kind is Primitive.PLACE else (0.0, 0.0)
        tspace = self.spaces["target"]
        if isinstance(tspace, spaces.MultiDiscrete):
            x, y = target  # type: ignore[misc]
            if not (float(x).is_integer() and float(y).is_integer()):
                return None
            t = np.array([int(x), int(y)], dtype=tspace.dtype)
        else:
            t = np.asarray(target, dtype=np.float32)
        return {"primitive": np.int64(enc.action_class(action)), "target": t}


class CubeSwap(gym.Env):
    """Swap two cubes with Pick/Place under failures; ``Done`` ends the episode.

    Reward is 1 when ``Done`` is emitted in a solved state, else 0 (``info["is_success"]``
    says the same as a bool at every step). An inapplicable action changes nothing and is
    reported in ``info["inapplicable"]`` (``strict=True`` raises).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 2}

    def __init__(
        self,
        grid: int = 10,
        continuous: bool = False,
        p: float = 0.2,
        max_steps: int = 1000,
        render_mode: str | None = None,
        strict: bool = False,
    ) -> None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer):
            raise NeuroplannerError(f"max_steps must be an integer, got {max_steps!r}")
        if max_steps < 1:
            raise NeuroplannerError(f"step budget must be at least 1, got {max_steps}")
        if not isinstance(strict, bool):
            raise NeuroplannerError(f"strict must be True or False, got {strict!r}")
        self.domain = Domain(grid, continuous)
        self.encoding = Encoding(self.domain)
        self.default_failures = FailureModel(p)
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.strict = strict
        hi = 1.0 if continuous else float(grid - 1)
        self.observation_space = spaces.Box(-1.0, hi, (self.encoding.n_obs,), np.float32)
        target = (
            spaces.Box(0.0, 1.0, (2,), np.float32)
            if continuous
            else spaces.MultiDiscrete([grid, grid])
        )
        self.action_space = ActionSpace(self.encoding, target)
        self.task: Task | None = None

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Options: ``task`` (a :class:`Task` of two cubes, checked as the rearrangement checks
        its tasks), ``failures`` (a :class:`FailureModel`), ``rng`` (a
        ``numpy.random.Generator`` the episode draws from instead of the seeded
        ``np_random``: its task when none is given, its failures, the cells failed places drop
        on; a collector whose episodes share one stream, as the swap dataset's limit cases do,
        passes it). The first observation is checked by the same rules the planner's ``act``
        applies (:func:`check_row`)."""
        options = options or {}
        self._begin(seed, options.get("task"), options.get("rng"))
        self.failures = FailureModel.option(options, self.default_failures)
        self.state = self._task.initial_state
        return self._obs(first=True), self._info(self.state)

    def _begin(self, seed: int | None, task: Task | None, rng: Any = None) -> None:
        """What every swap episode starts with, here and on the Panda: the env seeded, the
        task (the reset option ``task``, else :meth:`_random_task`), the counters at zero.
        Each env then keeps its own failure model (:meth:`FailureModel.option`). ``rng``, when
        given, replaces the seeded ``np_random`` (the reset option of :meth:`reset`)."""
        super().reset(seed=seed)
        if rng is not None:
            if not isinstance(rng, np.random.Generator):
                raise NeuroplannerError(
                    f"reset option rng must be a numpy.random.Generator, got {rng!r}"
                )
            self.np_random = rng
        if task is not None:
            check_task(self.domain, task, self.encoding.n_cubes)
        self.task = task or self._random_task()
        check_row(self.encoding, self.encoding.compact_obs(self.task.initial_state, self.task.temp))
        self.tracker = AttemptTracker()
        self.t = 0
        self.primitive_failures = 0

    def _random_task(self) -> Task:
        return random_swap_task(self.domain, self.np_random)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        act = self.to_action(action)
        info: dict[str, Any] = {"failed": False, "inapplicable": None, "action": act}
        terminated = False
        reward = 0.0
        if act.kind is Primitive.DONE:
            terminated = True
        elif (why := self.domain.inapplicable(self.state, act)) is not None:
            if self.strict:
                self.domain.check(self.state, act)
            info["inapplicable"] = why
        else:
            att = self.tracker.next(self.t, act)
            fail = self.failures.fails(att, self.np_random)
            self.tracker.record(att, fail)
            info["failed"] = fail
            self.primitive_failures += fail
            if fail:
                self.state = self.domain.apply_failed(self.state, act, self.np_random)
            else:
                self.state = self.domain.apply(self.state, act)
        self.t += 1
        solved = self._task.solved(self.state, self.domain)
        if terminated and solved:
            reward = 1.0
        info["solved"] = solved
        info["is_success"] = bool(terminated and solved)
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(first=False), reward, terminated, truncated, info

    @staticmethod
    def tally(extras: dict[str, float], info: dict[str, Any]) -> None:
        """Add one step's counts to the harness's record: failed and inapplicable primitives."""
        extras["failures"] = extras.get("failures", 0) + bool(info["failed"])
        extras["inapplicable"] = extras.get("inapplicable", 0) + (info["inapplicable"] is not None)

    def render(self) -> str | np.ndarray | None:
        temp = self.task.temp if self.task else None
        if self.render_mode == "ansi":
            return board(self.domain, self.state, temp)
        if self.render_mode == "rgb_array":
            return frame(self.domain, self.state, temp)
        return None

    # --- helpers ---------------------------------------------------------------------------------
    def _obs(self, first: bool) -> np.ndarray:
        return self.encoding.compact_obs(self.state, self._task.temp if first else None)

    @property
    def _task(self) -> Task:
        if self.task is None:
            raise NeuroplannerError("call reset() before step()")
        return self.task

    def _info(self, state: State) -> dict[str, Any]:
        """The reset info: the step info's keys that make sense before any action."""
        return {
            "solved": self._task.solved(state, self.domain),
            "failed": False,
            "is_success": False,
        }

    def to_action(self, action: Any) -> Action:
        """Accept an :class:`Action` (its arguments checked) or the action space's dict."""
        if isinstance(action, Action):
            return check_action(action, self.encoding.n_cubes)
        try:
            cls = int(action["primitive"])
            tx, ty = (float(v) for v in np.asarray(action["target"]).reshape(2))
        except (KeyError, TypeError, ValueError) as e:
            raise NeuroplannerError(f"not a CubeSwap action: {action!r} ({e})") from None
        if not 0 <= cls < self.encoding.n_actions:
            raise NeuroplannerError(
                f"primitive class {cls} out of range 0..{self.encoding.n_actions - 1}"
            )
        return self.encoding.action_of(cls, (tx, ty))
