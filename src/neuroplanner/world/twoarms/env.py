"""``TwoArms``: the two-arm grid rearrangement as a Gymnasium environment, and its episode loop.

As ``Rearrange-v0`` (``world/rearrange_env.py``): the task (goals, buffer) is observed at reset
only; the environment decides failures (probability ``p`` per primitive, the one-arm world's
rules), disturbances (probability ``q`` per tick, the one-arm world's :class:`Disturbance`) and
success. There is no Done: the episode ends on the tick that solves the table, and that tick's
count is the **makespan**.

Randomness, per episode: the task from ``self.np_random``, then three spawned streams, for
failure draws (left arm first), for where failed places drop, and for disturbances.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import AttemptTracker, FailureModel, State, Task
from neuroplanner.world.rearrange import Disturbance, check_task, random_task, step_budget
from neuroplanner.world.twoarms.expert import Assign, expert_joint
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    WAIT,
    ArmAction,
    ArmFeedback,
    JointAction,
    Op,
    TwoArmDomain,
    TwoArmState,
    arm_pick,
    arm_place,
    check_state,
    conflict,
    initial_state,
    solved,
)

ENV_ID = "neuroplanner/TwoArms-v0"
HELD = -1.0
MAX_EPISODE_STEPS = step_budget(64)  # the registered cap; each env truncates at 20 N + 100
LIVELOCK = 6  # the same joint action from the same state this often, unperturbed: no progress


class TwoArmsEnv(gym.Env):
    """Two arms rearrange ``cubes`` cubes on a ``grid`` x ``grid`` table.

    Observation (a dict): ``positions`` (N, 2), ``-1`` while held; ``held`` (2,) per arm
    (0 = empty, ``i + 1`` = cube ``i``); ``reach`` (2, 2), each arm's first and last column;
    ``goals`` (N, 2) and ``buffer`` (2,), real at reset and ``-1`` afterwards. Action: a pair
    of :class:`ArmAction` (left, right) or ``{"left": a, "right": a}`` with ``a`` a dict
    ``{"primitive": 0 Wait | 1 Pick | 2 Place, "cube": i, "target": (x, y)}``. Reward 1 on the
    tick that solves the table. ``info``: ``is_success``, ``makespan`` (ticks so far),
    ``arm_conflicts`` (this episode's, so far), ``conflict`` (this tick's, or None),
    ``inapplicable`` and ``failed`` per arm, ``disturbed`` (the moved cube or None),
    ``livelock`` (None, or why the episode ended for want of progress: the same joint action
    sent ``livelock`` times from the same state, counting only ticks with no failed primitive,
    and counting afresh after a failed place or a disturbance, which move a cube by chance;
    that tick runs nothing, and the episode ends unsolved).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 2}

    def __init__(
        self,
        cubes: int = 4,
        grid: int = 10,
        split: float = 0.6,
        p: float = 0.0,
        q: float = 0.0,
        max_steps: int | None = None,
        render_mode: str | None = None,
        livelock: int = LIVELOCK,
    ) -> None:
        if cubes < 1:
            raise NeuroplannerError(f"a rearrangement needs at least one cube, got {cubes}")
        self.domain = TwoArmDomain(grid, split)
        if cubes > grid**2 - 1:
            raise NeuroplannerError(
                f"{cubes} cubes do not fit a {grid}x{grid} grid with a free buffer: "
                f"use at most {grid**2 - 1}"
            )
        self.n_cubes = cubes
        self.default_p, self.default_q = FailureModel(p).p, Disturbance(q).q
        self.max_steps = max_steps if max_steps is not None else step_budget(cubes)
        if self.max_steps < 1:
            raise NeuroplannerError(f"step budget must be at least 1, got {self.max_steps}")
        if livelock < 1:
            raise NeuroplannerError(f"the livelock count must be at least 1, got {livelock}")
        self.livelock = livelock
        self.render_mode = render_mode
        hi = float(grid - 1)
        self.observation_space = spaces.Dict(
            {
                "positions": spaces.Box(HELD, hi, (cubes, 2), np.float32),
                "held": spaces.MultiDiscrete([cubes + 1, cubes + 1]),
                "reach": spaces.Box(0.0, hi, (2, 2), np.float32),
                "goals": spaces.Box(HELD, hi, (cubes, 2), np.float32),
                "buffer": spaces.Box(HELD, hi, (2,), np.float32),
            }
        )
        arm = spaces.Dict(
            {
                "primitive": spaces.Discrete(3),
                "cube": spaces.Discrete(cubes),
                "target": spaces.MultiDiscrete([grid, grid]),
            }
        )
        self.action_space = spaces.Dict({"left": arm, "right": arm})
        self.task: Task | None = None
        self.state = TwoArmState(tuple(None for _ in range(cubes)), (None, None))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict]:
        """Options: ``task``, ``state`` (a legal :class:`TwoArmState`), ``p`` / ``failures``
        (a :class:`FailureModel`, applied to each arm's attempts), ``q`` / ``disturbance``."""
        super().reset(seed=seed)
        options = options or {}
        dom = self.domain
        task = options.get("task") or random_task(dom.table, self.n_cubes, self.np_random)
        if task.n_cubes != self.n_cubes:
            raise NeuroplannerError(
                f"the task has {task.n_cubes} cubes but this env was made for {self.n_cubes}: "
                "make the env with cubes=N"
            )
        check_task(dom.table, task)
        self.task = task
        self.failures = options.get("failures") or FailureModel(options.get("p", self.default_p))
        self.disturbance = options.get("disturbance") or Disturbance(
            options.get("q", self.default_q)
        )
        seeds = self.np_random.integers(0, 2**63, size=3)
        self.fail_rng, self.drop_rng, self.disturb_rng = (np.random.default_rng(s) for s in seeds)
        self.state = options.get("state") or initial_state(task)
        check_state(dom, task, self.state)
        self.trackers = (AttemptTracker(), AttemptTracker())
        self.t = 0
        self.conflicts = 0
        self.visits: dict[tuple[TwoArmState, JointAction], int] = {}
        ok = solved(task, self.state)
        return self._obs(first=True), {"is_success": ok, "makespan": 0, "arm_conflicts": 0}

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict]:
        assert self.task is not None, "call reset() first"
        joint = to_joint(action)
        start = self.state
        info: dict[str, Any] = {
            "action": joint,
            "failed": [False, False],
            "inapplicable": [None, None],
            "conflict": conflict(joint),
            "disturbed": None,
            "livelock": None,
        }
        key = (start, joint)
        sent = self.visits.get(key, 0) + 1
        if sent >= self.livelock:
            # the same joint action from the same state again and again and nothing changed in
            # between: end the episode now and say so, rather than run out the tick budget
            info["livelock"] = (
                f"no progress: left {joint[LEFT]}, right {joint[RIGHT]} sent {sent} times from "
                "the same state"
            )
            self.t += 1
            info.update(is_success=False, makespan=self.t, arm_conflicts=self.conflicts)
            return self._obs(first=False), 0.0, True, False, info
        if info["conflict"] is not None:
            self.conflicts += 1  # counted, never executed
        else:
            runs = [
                (arm, f)
                for arm in (LEFT, RIGHT)
                if (f := self._attempt(start, arm, joint, info)) is not None
            ]
            # successes first: a failed place's drop then keeps clear of the other arm's target
            order = sorted(runs, key=lambda r: r[1])
            for k, (arm, fail) in enumerate(order):
                later = [joint[b] for b, _ in order[k + 1 :]]  # the other arm's, still to run
                keep = later[0].target if later and later[0].kind is Op.PLACE else None
                self.state = self.domain.apply_arm(
                    self.state, arm, joint[arm], fail, self.drop_rng, keep_clear=keep
                )
        before = self.state
        view = self.disturbance.apply(
            self.domain.table, State(before.positions, None), self.disturb_rng
        )
        if view.positions != before.positions:
            self.state = TwoArmState(view.positions, before.held)
            info["disturbed"] = next(
                i
                for i, (a, b) in enumerate(zip(before.positions, view.positions, strict=True))
                if a != b
            )
        dropped = any(f and joint[a].kind is Op.PLACE for a, f in enumerate(info["failed"]))
        if dropped or info["disturbed"] is not None:
            # chance moved a cube (a failed place drops it on a random cell, a push): the world
            # took a turn no policy chose, so the loops counted so far need not recur
            self.visits.clear()
        elif not any(info["failed"]):
            self.visits[key] = sent  # a retry after a failed pick (nothing moved) is not counted
        self.t += 1
        ok = solved(self.task, self.state)
        info.update(is_success=ok, makespan=self.t, arm_conflicts=self.conflicts)
        truncated = not ok and self.t >= self.max_steps
        return self._obs(first=False), float(ok), ok, truncated, info

    def _attempt(self, start: TwoArmState, arm: int, joint: JointAction, info: dict) -> bool | None:
        """Whether ``arm``'s primitive fails (drawn now), None if it does not run."""
        act = joint[arm]
        if act.kind is Op.WAIT:
            return None
        if (why := self.domain.inapplicable(start, arm, act)) is not None:
            info["inapplicable"][arm] = why
            return None
        att = self.trackers[arm].next(self.t, act.one_arm())
        fail = self.failures.fails(att, self.fail_rng)
        self.trackers[arm].record(att, fail)
        info["failed"][arm] = fail
        return fail

    @staticmethod
    def tally(extras: dict[str, float], info: dict[str, Any]) -> None:
        """Add one tick's counts to the harness's record: failed and inapplicable primitives
        (per arm), disturbances; the arm conflicts so far; 1 livelock if the tick ended the
        episode for want of progress."""
        extras["failures"] = extras.get("failures", 0) + sum(bool(f) for f in info["failed"])
        extras["disturbances"] = extras.get("disturbances", 0) + (info["disturbed"] is not None)
        extras["inapplicable"] = extras.get("inapplicable", 0) + sum(
            w is not None for w in info["inapplicable"]
        )
        extras["arm_conflicts"] = int(info["arm_conflicts"])
        extras["livelocks"] = extras.get("livelocks", 0) + bool(info.get("livelock"))

    def render(self) -> str | None:
        if self.task is None or self.render_mode != "ansi":
            return None
        return board(self.domain, self.task, self.state)

    def _obs(self, first: bool) -> dict[str, Any]:
        assert self.task is not None
        return observation(self.domain, self.state, self.task if first else None)


def board(dom: TwoArmDomain, task: Task, state: TwoArmState) -> str:
    """A text board: cube letters, ``.`` free, ``+`` a free band cell, and the hands."""
    from neuroplanner.world.domain import cube_name

    occ = {(p[0], p[1]): i for i, p in enumerate(state.positions) if p is not None}
    rows = []
    for y in reversed(range(dom.grid)):
        row = ""
        for x in range(dom.grid):
            j = occ.get((float(x), float(y)))
            row += (cube_name(j) if j is not None else "+" if dom.in_band((x, y)) else ".")[0]
        rows.append(row)
    hands = ["-" if h is None else cube_name(h) for h in state.held]
    return "\n".join(rows) + f"\nleft holds {hands[0]}, right holds {hands[1]}"


def observation(dom: TwoArmDomain, state: TwoArmState, task: Task | None = None) -> dict:
    """The observation dict of ``state``; goals and buffer real only if ``task`` is given."""
    n = len(state.positions)
    pos = np.array([p if p is not None else (HELD, HELD) for p in state.positions], np.float32)
    goals = np.full((n, 2), HELD, np.float32)
    buffer = np.full(2, HELD, np.float32)
    if task is not None:
        goals[:] = np.asarray(task.goal, np.float32)
        buffer[:] = np.asarray(task.temp, np.float32)
    held = np.array([0 if h is None else h + 1 for h in state.held], np.int64)
    reach = np.array([dom.column_range(LEFT), dom.column_range(RIGHT)], np.float32)
    return {"positions": pos, "held": held, "reach": reach, "goals": goals, "buffer": buffer}


def state_of(obs: dict[str, Any] | TwoArmState) -> TwoArmState:
    """The state an observation carries (a :class:`TwoArmState` passes through)."""
    if isinstance(obs, TwoArmState):
        return obs
    held = [int(h) - 1 for h in np.asarray(obs["held"]).reshape(2)]
    pos = tuple(
        None if i in held else (float(x), float(y))
        for i, (x, y) in enumerate(np.asarray(obs["positions"]))
    )
    left, right = (None if h < 0 else h for h in held)
    return TwoArmState(pos, (left, right))


def to_joint(action: Any) -> JointAction:
    """A joint action from a pair of :class:`ArmAction` or the action space's dict."""
    if (
        isinstance(action, tuple)
        and len(action) == 2
        and all(isinstance(a, ArmAction) for a in action)
    ):
        return (action[0], action[1])
    try:
        return (_arm_action(action["left"]), _arm_action(action["right"]))
    except (KeyError, TypeError, IndexError) as e:
        raise NeuroplannerError(f"not a TwoArms action: {action!r} ({e})") from None


def _arm_action(a: Any) -> ArmAction:
    if isinstance(a, ArmAction):
        return a
    try:
        kind = int(a["primitive"])
        if kind == Op.WAIT:
            return WAIT
        if kind == Op.PICK:
            return arm_pick(int(a["cube"]))
        if kind == Op.PLACE:
            tx, ty = (float(v) for v in np.asarray(a["target"]).reshape(2))
            return arm_place(tx, ty)
    except (KeyError, TypeError, ValueError) as e:
        raise NeuroplannerError(f"not an arm action: {a!r} ({e})") from None
    raise NeuroplannerError(f"arm primitive {kind} out of range: 0 Wait, 1 Pick, 2 Place")


# --- the expert as a policy (the loop is neuroplanner.world.harness.run_episode) ---------
@dataclass
class TwoArmExpert:
    """The greedy-parallel expert as a policy; ``concurrent`` and ``assign`` give the
    one-arm-at-a-time and nearest-arm baselines (``baselines/twoarms.py``)."""

    domain: TwoArmDomain
    concurrent: bool = True
    assign: Assign = "reach"
    label: str = "expert"
    task: Task | None = None

    @property
    def name(self) -> str:
        return self.label

    def reset(self, task: Task) -> None:
        self.task = task

    def act(self, obs: Any, feedback: ArmFeedback | None = None) -> JointAction:
        """The joint action for ``obs``; ``feedback`` (per arm) rules options out."""
        if self.task is None:
            raise NeuroplannerError("call reset(task) before act(obs)")
        return expert_joint(
            self.domain,
            self.task,
            state_of(obs),
            concurrent=self.concurrent,
            assign=self.assign,
            feedback=feedback,
        )
