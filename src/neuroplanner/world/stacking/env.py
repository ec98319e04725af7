"""``Stack``: Blocksworld under failures and disturbances as a Gymnasium environment.

Observation (a dict, every step; the goal is in every observation, as RL users need it):

* ``below`` (n,) int: the block under each block, ``-1`` table, ``-2`` held.
* ``atoms`` (2n + 1, 3) int: the state's ground atoms, one row ``(predicate, arg1, arg2)``
  each, predicates ``0 on, 1 ontable, 2 clear, 3 holding, 4 handempty`` (:data:`PREDICATES`),
  unused arguments and padding rows ``-1``; rows in the order of :func:`state.atoms`.
* ``goal`` (2n, 3) int: the goal's atoms, same coding (:func:`state.goal_atoms`).
* ``goal_below`` (n,) int: the goal as an array, ``-1`` table, ``-3`` when the goal says
  nothing of that block.

Action: a :class:`StackAction` or ``(op, block, dest)`` with ``op`` 0 pickup, 1 putdown,
2 stack, 3 unstack, 4 done and ``dest`` in ``0..n`` (``n`` = the table). Per step a
pickup/unstack fails with probability ``p`` (the block stays), a stack/putdown with ``p`` (the
block falls onto the table); then with probability ``q`` a disturbance moves one clear block
onto the table or onto another clear block. An inapplicable action changes nothing and is
counted (``info["infeasible"]``). ``done`` ends the episode; reward 1 and
``info["is_success"]`` when the state is then a goal. Failures and disturbances draw from two
streams spawned from ``self.np_random`` at reset, so two policies taking the same actions see
the same failures.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.stacking.expert import StackExpert
from neuroplanner.world.stacking.generate import random_task
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Atom,
    Op,
    StackAction,
    StackState,
    StackTask,
    _apply_unchecked,
    atoms,
    goal_atoms,
    inapplicable,
    is_goal,
)

ENV_ID = "neuroplanner/Stack-v0"
PREDICATES = ("on", "ontable", "clear", "holding", "handempty")
NO_GOAL = -3


def encode_atoms(rows: list[Atom], index: dict[str, int], size: int) -> np.ndarray:
    """Atoms as ``(size, 3)`` ints (see the module docstring), padded with ``-1``."""
    out = np.full((size, 3), -1, np.int64)
    for k, atom in enumerate(rows):
        out[k, 0] = PREDICATES.index(atom[0])
        for j, name in enumerate(atom[1:]):
            out[k, 1 + j] = index[name]
    return out


class StackEnv(gym.Env):
    """Blocksworld of ``n`` blocks (a random task per episode) or one given ``task``."""

    metadata = {"render_modes": ["ansi"]}

    def __init__(
        self,
        n: int = 10,
        task: StackTask | None = None,
        p: float = 0.0,
        q: float = 0.0,
        max_steps: int | None = None,
        render_mode: str | None = None,
        idle_disturbance: bool = False,
        state_obs: bool = False,
    ) -> None:
        """``idle_disturbance``: a disturbance draws its destination among the table and the
        other clear blocks even for a block on the table already (drawing the table then moves
        nothing), as the stacking recipe's episodes draw it (``training.stacking``); by
        default such a block is only ever moved onto another block. ``state_obs``: the
        observation is the :class:`StackState` itself, no atom rows built (for a planner that
        reads the state, as :func:`~neuroplanner.baselines.stacking.policy_plan`'s do; outside
        the observation space, so not for RL users)."""
        if not (0.0 <= p < 1.0 and 0.0 <= q <= 1.0):
            raise NeuroplannerError(f"p={p} and q={q}: give 0 <= p < 1 and 0 <= q <= 1")
        self.n = task.n if task is not None else n
        if self.n < 1:
            raise NeuroplannerError(f"n={n}: a stacking world needs at least one block")
        self.fixed_task = task
        self.p, self.q = p, q
        self.idle_disturbance = idle_disturbance
        self.state_obs = state_obs
        self.max_steps = max_steps if max_steps is not None else 20 * self.n + 50
        self.render_mode = render_mode
        n_ = self.n
        self.observation_space = spaces.Dict(
            {
                "below": spaces.Box(HELD, n_ - 1, (n_,), np.int64),
                "atoms": spaces.Box(-1, n_, (2 * n_ + 1, 3), np.int64),
                "goal": spaces.Box(-1, n_, (2 * n_, 3), np.int64),
                "goal_below": spaces.Box(NO_GOAL, n_ - 1, (n_,), np.int64),
            }
        )
        self.action_space = spaces.MultiDiscrete([5, n_, n_ + 1])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """``options``: ``task`` (a :class:`StackTask` for this episode) and/or ``state``
        (start there instead of the task's start), ``rng`` (one ``numpy.random.Generator``
        the episode's failures and disturbances both draw from, in the order they happen,
        instead of the two streams spawned from ``np_random``: a collector whose episodes
        share one stream, as the stacking recipe's do, passes it)."""
        super().reset(seed=seed)
        opts = options or {}
        task = opts.get("task") or self.fixed_task or random_task(self.n, self.np_random)
        if task.n != self.n:
            raise NeuroplannerError(f"a task of {task.n} blocks in an environment of {self.n}")
        self.task: StackTask = task
        self.state: StackState = opts.get("state") or task.init
        rng = opts.get("rng")
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise NeuroplannerError(
                f"reset option rng must be a numpy.random.Generator, got {rng!r}"
            )
        if rng is None:
            seeds = self.np_random.integers(0, 2**63 - 1, 2)
            self._fail = np.random.default_rng(int(seeds[0]))
            self._disturb = np.random.default_rng(int(seeds[1]))
        else:
            self._fail = self._disturb = rng
        self._index = {b: i for i, b in enumerate(task.blocks)}
        self._goal = encode_atoms(goal_atoms(task), self._index, 2 * self.n)
        self._goal_below = np.array([NO_GOAL if g is None else g for g in task.goal], np.int64)
        self.steps = self.failures = self.disturbances = self.infeasible = 0
        return self._obs(), self._info(False)

    def to_action(self, action: Any) -> StackAction:
        if isinstance(action, StackAction):
            return action
        op, block, dest = (int(v) for v in action)
        return StackAction(Op(op), block, TABLE if dest == self.n else dest)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        act = self.to_action(action)
        self.steps += 1
        if act.op is Op.DONE:
            ok = is_goal(self.task, self.state)
            return self._obs(), float(ok), True, False, self._info(ok)
        if inapplicable(self.state, act) is not None:
            self.infeasible += 1
        elif self._fail.random() < self.p:
            self.failures += 1
            if act.op in (Op.STACK, Op.PUTDOWN):  # the block falls onto the table
                self.state = _apply_unchecked(self.state, StackAction(Op.PUTDOWN, act.block))
        else:
            self.state = _apply_unchecked(self.state, act)
        if self.q > 0 and self._disturb.random() < self.q:
            self._disturbance()
        return self._obs(), 0.0, False, self.steps >= self.max_steps, self._info(False)

    def _disturbance(self) -> None:
        s = self.state
        tops = s.tops()
        if not tops:
            return
        x = tops[int(self._disturb.integers(len(tops)))]
        table = [TABLE] if s.below[x] != TABLE or self.idle_disturbance else []
        dests = table + [y for y in tops if y != x]
        if not dests:
            return
        d = dests[int(self._disturb.integers(len(dests)))]
        below = list(s.below)
        below[x] = d
        self.state = StackState(tuple(below))
        self.disturbances += 1

    def _obs(self) -> Any:
        s = self.state
        if self.state_obs:
            return s
        return {
            "below": np.array(s.below, np.int64),
            "atoms": encode_atoms(atoms(s, self.task.blocks), self._index, 2 * self.n + 1),
            "goal": self._goal.copy(),
            "goal_below": self._goal_below.copy(),
        }

    def _info(self, success: bool) -> dict[str, Any]:
        return {
            "is_success": success,
            "steps": self.steps,
            "failures": self.failures,
            "disturbances": self.disturbances,
            "infeasible": self.infeasible,
        }

    @staticmethod
    def tally(extras: dict[str, float], info: dict[str, Any]) -> None:
        """The episode's counts for the harness's record (``info`` carries them cumulated)."""
        for k in ("failures", "disturbances", "infeasible"):
            extras[k] = int(info[k])

    def render(self) -> str | None:
        towers = self.state.towers()
        names = self.task.blocks
        lines = [" ".join(names[i] for i in t) for t in towers]
        if self.state.held is not None:
            lines.append(f"hand: {names[self.state.held]}")
        return "\n".join(lines)


def state_of(obs: Any) -> StackState:
    """The state an observation shows (a :class:`StackState` passes through; a dict may carry
    it as ``state`` or as the ``below`` array)."""
    if isinstance(obs, StackState):
        return obs
    if isinstance(obs.get("state"), StackState):
        return obs["state"]
    return StackState(tuple(int(v) for v in obs["below"]))


class ExpertPolicy:
    """The expert through the policy contract: ``reset(task)``, ``act(obs)``."""

    def __init__(self, table: bool = True) -> None:
        self.table = table
        self._ex: StackExpert | None = None

    @property
    def name(self) -> str:
        return "expert" if self.table else "gn1"

    def reset(self, task: StackTask) -> None:
        self._ex = StackExpert(task, task.init, self.table)

    def act(self, obs: dict[str, Any]) -> StackAction:
        if self._ex is None:
            raise NeuroplannerError("call reset(task) before act(obs)")
        return self._ex.action(state_of(obs))
