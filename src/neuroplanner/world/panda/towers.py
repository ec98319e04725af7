"""``PandaStack``: Blocksworld towers on the simulated Franka Panda (``PandaStack-v0``).

The stacking world's task (a :class:`~neuroplanner.world.stacking.state.StackTask`: who stands on
whom at the start and in the goal, towers of up to ``max_height`` cubes) with 3 cm cubes on the
PyBullet table. The planner's :class:`~neuroplanner.world.stacking.state.StackAction` is run by
the Panda: ``pickup``/``unstack`` is a top-down grasp of the cube where it is, ``stack`` sets the
held cube centred on the other's top, ``putdown`` on the free table spot the motion layer
chooses (``tower_motion.py``). Observation: ``below`` and ``goal_below`` as ``Stack-v0``'s.

* **Failures come from physics.** ``p`` decides only whether a primitive is perturbed, as in the
  other Panda worlds (``PerturbConfig``: a grasp aimed 10-30 mm off the cube's centre; the hand
  opening during transport; a release 4-14 cm too high); what follows (a tower toppled by a
  dropped cube, a cube landing tilted, a miss) is the simulation's.
* **Perception** reads the ``on`` relations from poses after every primitive: the true poses,
  or with ``perception="camera"`` the depth camera's estimates (``vision.py``); a cube rests on
  the cube about one edge below it (``on_relations``), else on the table; at most one cube per
  support (the best centred; another on it counts as on the table and is tidied).
* **The tidy reflex** (the executive, below the planner): a clear cube that is not seated
  (tilted, not resting flat on the table or on a cube's top, or more than ``seat_tol``
  beside its support's centre, or a lone cube off every spot) is picked up and set down again,
  unperturbed: back centred on its support if it was merely off-centre there, else on a free
  spot (the planner then sees it on the table). A cube it cannot grasp is pushed to where a
  grasp reaches it (``tower_push.py``); one no push frees stays as perception sees it (a
  tilted cube is on the table for the planner).
* **Infeasibility.** Every command is checked before it is sent (IK, the hand at its lowest
  pose, the whole path, RRT-Connect around a colliding transport); a command that fails is
  *refused* (``info["refused"]``, it moves nothing; the tidy reflex runs after it as after a
  primitive). An unperturbed command whose motion then
  touches a cube it does not handle was *sent infeasible* (``info["sent_infeasible"]``,
  ``ContactMonitor``).
* **Livelock**: the same command from the same perceived state ``livelock`` times (unperturbed
  or refused) ends the episode, said in ``info["livelock"]``.

``done`` ends the episode; success (reward 1) when the true poses satisfy the goal, no cube is
tilted and the hand is empty. A cube off the table ends it unsolved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Attempt, FailureModel, cube_name
from neuroplanner.world.panda.executive import FULL_OPEN, PerturbConfig
from neuroplanner.world.panda.feasibility import Infeasible, motion_planner
from neuroplanner.world.panda.paths import PathChecker
from neuroplanner.world.panda.perception import (
    TILT_DEG,
    CubeReport,
    Status,
    held_by_hand,
    perceive,
)
from neuroplanner.world.panda.primitives import (
    Arm,
    MotionConfig,
    Perturbation,
    Plan,
    execute_pick,
    execute_place,
)
from neuroplanner.world.panda.scene import Scene, SceneConfig, Snapshot, shared_scene
from neuroplanner.world.panda.tower_motion import (
    TOWER_MOTION,
    TOWER_SCENE,
    ContactMonitor,
    SpotConfig,
    check_path,
    free_spots,
    plan_put,
    transport_height,
)
from neuroplanner.world.panda.tower_push import PushConfig
from neuroplanner.world.panda.tower_tidy import tidy, unseated
from neuroplanner.world.panda.vision import Camera, CameraConfig, on_relations
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    inapplicable,
    is_goal,
)

ENV_ID = "neuroplanner/PandaStack-v0"
NO_GOAL = -3


@dataclass(frozen=True)
class TowerConfig:
    """The tower world's task sizes and the executive's tolerances."""

    max_height: int = 5  # tallest tower of a start or goal
    seat_tol: float = 0.008  # m: a cube farther beside its support's centre is re-seated
    spot_tol: float = 0.012  # m: a lone table cube farther from every spot is set on one
    tidy_rounds: int = 4
    livelock: int = 6
    settle_s: float = 0.2  # simulated seconds for the table to come to rest at the start


def random_towers(n: int, max_height: int, rng: np.random.Generator) -> list[list[int]]:
    """A random order of the ``n`` cubes cut into towers of 1..``max_height`` (each height
    uniform up to what is left)."""
    order = [int(v) for v in rng.permutation(n)]
    out, k = [], 0
    while k < n:
        h = int(rng.integers(1, min(max_height, n - k) + 1))
        out.append(order[k : k + h])
        k += h
    return out


def random_tower_task(n: int, max_height: int, rng: np.random.Generator) -> StackTask:
    """A tower task: start and goal both random tower arrangements (``random_towers``), drawn
    again until the start is not already the goal."""
    names = tuple(cube_name(i) for i in range(n))
    while True:
        init = StackState.from_towers(n, random_towers(n, max_height, rng))
        goal = StackState.from_towers(n, random_towers(n, max_height, rng))
        task = StackTask(names, init, goal.below)
        if n == 1 or not is_goal(task, init):
            return task


def read_towers(reports: list[CubeReport], edge: float) -> StackState:
    """The :class:`StackState` that perception shows: the held cube (the hand's sensing), each
    other cube on the cube ``on_relations`` finds under it, else on the table; where two rest
    on one cube, the one nearer its centre (the other counts as on the table)."""
    n = len(reports)
    below = [TABLE] * n
    held = [r.cube for r in reports if r.status is Status.HELD]
    for c in held[:1]:
        below[c] = HELD
    on = on_relations(reports, edge)
    by_support: dict[int, list[int]] = {}
    for c, s in on.items():
        if s is not None and below[c] != HELD:
            by_support.setdefault(s, []).append(c)
    for s, cs in sorted(by_support.items()):
        best = min(cs, key=lambda c: (_beside(reports[c], reports[s]), c))
        below[best] = s
    return StackState(tuple(below))


def _beside(a: CubeReport, b: CubeReport) -> float:
    return math.hypot(a.xyz[0] - b.xyz[0], a.xyz[1] - b.xyz[1])


class PandaStack(gym.Env):
    """Blocksworld of ``cubes`` cubes on the Panda's table (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        cubes: int = 8,
        p: float = 0.2,
        max_steps: int | None = None,
        render_mode: str | None = None,
        towers: TowerConfig | None = None,
        spots: SpotConfig | None = None,
        scene: SceneConfig | None = None,
        motion: MotionConfig | None = None,
        perturb: PerturbConfig | None = None,
        perception: str = "truth",
        camera: CameraConfig | None = None,
        tidy: bool = True,
        probe: bool = False,
        push: PushConfig | None = None,
    ) -> None:
        if not 0.0 <= p < 1.0:
            raise NeuroplannerError(f"p={p}: give 0 <= p < 1")
        self.towers = towers or TowerConfig()
        self.spots = spots or SpotConfig()
        room = self.spots.per_side**2
        if not 1 <= cubes <= room:
            raise NeuroplannerError(
                f"cubes={cubes}: the tower table has {room} spots, give 1 to {room} cubes"
            )
        if perception not in ("truth", "camera"):
            raise NeuroplannerError(f"unknown perception {perception!r}: use truth or camera")
        self.n, self.p = cubes, p
        self.max_steps = max_steps if max_steps is not None else 20 * cubes + 50
        self.render_mode = render_mode
        self.cfg = scene or TOWER_SCENE
        self.motion = motion or TOWER_MOTION
        self.perturb = perturb or PerturbConfig()
        self.tidy, self.probe = tidy, probe
        self.push = push or PushConfig()
        self.scene: Scene = shared_scene(self.cfg, cubes)
        self.planner = motion_planner(self.cfg, cubes, self.motion)
        self.paths = PathChecker(self.planner)
        self.camera = Camera(camera or CameraConfig()) if perception == "camera" else None
        self.monitor = ContactMonitor()
        n = cubes
        self.observation_space = spaces.Dict(
            {
                "below": spaces.Box(HELD, n - 1, (n,), np.int64),
                "goal_below": spaces.Box(NO_GOAL, n - 1, (n,), np.int64),
            }
        )
        self.action_space = spaces.MultiDiscrete([5, n, n + 1])
        self.task: StackTask | None = None
        self._snap: Snapshot | None = None

    # --- gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Options: ``task`` (a :class:`StackTask` of ``cubes`` blocks, nothing held), ``p`` or
        ``failures`` (a :class:`FailureModel`)."""
        super().reset(seed=seed)
        opts = options or {}
        task = opts.get("task") or random_tower_task(self.n, self.towers.max_height, self.np_random)
        if task.n != self.n:
            raise NeuroplannerError(f"a task of {task.n} blocks in a tower world of {self.n}")
        if task.init.held is not None:
            raise NeuroplannerError("a tower task starts with the hand empty")
        self.task = task
        self.failures = opts.get("failures") or FailureModel(opts.get("p", self.p))
        self.percept_rng = np.random.default_rng(
            [int(seed), 2] if seed is not None else self.np_random.integers(2**63)
        )
        self.attempts = 0  # primitive attempts sent to the arm, the failure model's index
        self.t = 0
        self.primitive_failures = self.refused = self.sent_infeasible = 0
        self.inapplicable = self.toppled = self.tidied = self.pushes = 0
        self.percepts = self.percept_wrong = 0
        self.lost = False
        self.phase = ""
        self.visits: dict[tuple[tuple[int, ...], str], int] = {}
        self.grip = self.motion.open_width
        self._lay_out(task.init)
        return self._obs(), {"solved": False, "reports": self.reports}

    def _lay_out(self, init: StackState) -> None:
        """Each start tower on its own spot (drawn from the env's stream), cubes stacked flat."""
        s, half = self.scene, self.cfg.cube / 2
        spots = self.spots.spots(s)
        towers = init.towers()
        where = self.np_random.choice(len(spots), len(towers), replace=False)
        xy = [(0.0, 0.0)] * self.n
        level = [0] * self.n
        for t, k in zip(towers, where, strict=True):
            for h, c in enumerate(t):
                xy[c], level[c] = spots[int(k)], h
        s.layout([s.cell_coords(x, y) for x, y in xy])
        for c in range(self.n):
            z = half + level[c] * (self.cfg.cube + 0.0005)
            s.pb.resetBasePositionAndOrientation(
                s.cubes[c], (*xy[c], z), (0, 0, 0, 1), physicsClientId=s.cid
            )
        s.owner = self
        s.recorder, s.record_every = self.monitor, 4
        self.monitor.watch(None)
        Arm(s, self.motion).hold()
        s.step(max(1, round(self.towers.settle_s / self.cfg.timestep)))
        s.deepest = (0.0, "")
        s.probe = self.probe
        if self.camera is not None:
            self.camera.reset()
        self._perceive()

    def to_action(self, action: Any) -> StackAction:
        if isinstance(action, StackAction):
            return action
        op, block, dest = (int(v) for v in action)
        return StackAction(Op(op), block, TABLE if dest == self.n else dest)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if self.task is None:
            raise NeuroplannerError("PandaStack: call reset() before step()")
        act = self.to_action(action)
        info: dict[str, Any] = {
            "action": act,
            "failed": False,
            "outcome": None,
            "perturbation": None,
            "refused": None,
            "sent_infeasible": None,
            "inapplicable": None,
            "tidied": [],
            "toppled": 0,
            "livelock": None,
        }
        self.t += 1
        if act.op is Op.DONE:
            ok = self.solved()
            info.update(solved=ok, lost=self.lost, reports=self.reports)
            return self._obs(), float(ok), True, False, info
        key = (self.state.below, str(act))
        sent = self.visits.get(key, 0) + 1
        terminated = False
        if sent >= self.towers.livelock:
            info["livelock"] = f"no progress: {act} sent {sent} times from the same state"
            terminated = True
        elif (why := inapplicable(self.state, act)) is not None:
            info["inapplicable"] = why
            self.inapplicable += 1
        else:
            self._restore()
            self._execute(act, info)
            terminated = self.lost
        if info["refused"] is not None or info["perturbation"] is None:
            self.visits[key] = sent
        info.update(solved=self.solved(), lost=self.lost, reports=self.reports)
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(), 0.0, terminated, truncated, info

    def _obs(self) -> dict[str, Any]:
        assert self.task is not None
        goal = [NO_GOAL if g is None else g for g in self.task.goal]
        return {
            "below": np.array(self.state.below, np.int64),
            "goal_below": np.array(goal, np.int64),
        }

    def solved(self) -> bool:
        """The true poses satisfy the goal, no cube is tilted or lost, the hand is empty."""
        assert self.task is not None
        if any(r.tilt > TILT_DEG or r.status is Status.OFF_TABLE for r in self.truth):
            return False
        return is_goal(self.task, self.true_state)

    # --- execution ---------------------------------------------------------------------------
    def _execute(self, act: StackAction, info: dict[str, Any]) -> None:
        # the failure model sees the attempt's index and step (its p and script apply; the
        # grid's stress rules, which read a grid primitive, do not)
        att = Attempt(self.attempts, self.t, act, 0, False, -1)  # type: ignore[arg-type]
        pert = self._draw(act) if self.failures.fails(att, self.np_random) else None
        info["perturbation"] = pert.kind if pert else None
        before = self.true_state
        arm = Arm(self.scene, self.motion)
        arm.finger_target = self.grip
        arm.hold()
        plan = self._plan(act, arm, None)
        if isinstance(plan, Plan):
            held = self.state.held
            plan = check_path(
                self.scene, self.planner, self.paths, plan, act.block, held, self.motion.open_width
            )
        if isinstance(plan, Infeasible):
            info["refused"] = str(plan)
            info["perturbation"] = None
            self.refused += 1
            if self.tidy:  # the reflex may move what the refused command could not reach
                info["tidied"] = self._tidy(arm)
            return
        self.attempts += 1
        if pert is not None and pert.kind in ("offset", "high"):
            alt = self._plan(act, arm, pert)  # the perturbed motion, where one exists
            if isinstance(alt, Plan):
                plan = Plan(alt.above, alt.down, alt.xy, alt.yaw, alt.down_z, plan.via)
        self.monitor.watch({act.block})
        self._run(act, arm, plan, pert)
        self.monitor.watch(None)
        if pert is None and self.monitor.touched:
            info["sent_infeasible"] = self.monitor.what()
            self.sent_infeasible += 1
        self.grip = arm.finger_target
        self._perceive()
        fail, outcome = self._judge(act, before)
        moved = [
            c
            for c in range(self.n)
            if c != act.block and before.below[c] != self.true_state.below[c]
        ]
        info["toppled"] = len(moved)
        self.toppled += bool(moved)
        self.primitive_failures += fail
        info["failed"], info["outcome"] = (
            fail,
            outcome + (f", {len(moved)} others moved" * bool(moved)),
        )
        if self.tidy:
            info["tidied"] = self._tidy(arm)
        self.lost = any(r.status is Status.OFF_TABLE for r in self.truth)

    def _run(self, act: StackAction, arm: Arm, plan: Plan, pert: Perturbation | None) -> None:
        if act.op in (Op.PICKUP, Op.UNSTACK):
            execute_pick(arm, plan)
            return
        drop = pert.drop_at if pert is not None and pert.kind == "drop" else None
        execute_place(arm, plan, drop_at=drop)
        if held_by_hand(self.scene, act.block):
            # a cube wedged askew between the pads stays in the hand: open fully, once
            self.phase = "recovery: opening the hand fully (the cube stuck)"
            arm.grip(FULL_OPEN, self.motion.grip_s)
            self.phase = ""
            self.scene.step(round(self.motion.settle_s / self.cfg.timestep))

    def _plan(self, act: StackAction, arm: Arm, pert: Perturbation | None) -> Plan | Infeasible:
        """The motion of ``act`` (perturbed by ``pert``): a grasp, a place on a cube's top, or a
        place on the free spot nearest the hand; the transport above the tallest tower."""
        mp = self.planner
        held = None if act.op in (Op.PICKUP, Op.UNSTACK) else act.block
        z = transport_height(self.scene, self.motion, held)
        # near the base the hand reaches down only from lower: the usual fallbacks stay
        low = sorted({z - 0.025, z - 0.04, *self.motion.low_approach}, reverse=True)
        mp.motion = replace(self.motion, transport_z=z, low_approach=tuple(low))
        try:
            return self._plan_at(act, arm, pert)
        finally:
            mp.motion = self.motion

    def _plan_at(self, act: StackAction, arm: Arm, pert: Perturbation | None) -> Plan | Infeasible:
        s, mp, q = self.scene, self.planner, self.scene.arm_q()
        if act.op in (Op.PICKUP, Op.UNSTACK):
            shift = pert.offset if pert is not None and pert.kind == "offset" else (0.0, 0.0)
            return mp.plan_pick(s, act.block, q, shift=shift)
        height = pert.release_height if pert is not None and pert.kind == "high" else 0.0
        ee, yaw = arm.ee(), arm.hand_yaw()
        if act.op is Op.STACK:
            pos = s.cube_pose(act.dest)[0]
            top = float(pos[2]) + self.cfg.cube / 2
            xy = (float(pos[0]), float(pos[1]))
            return plan_put(mp, s, act.block, xy, top, ee, yaw, q, height)
        why: Plan | Infeasible = Infeasible("collision: no free table spot")
        for xy in free_spots(s, self.spots, act.block, (float(ee[0]), float(ee[1])))[:4]:
            why = plan_put(mp, s, act.block, xy, 0.0, ee, yaw, q, height)
            if isinstance(why, Plan):
                break
        return why

    def _judge(self, act: StackAction, before: StackState) -> tuple[bool, str]:
        """Did the primitive do what was asked (on the true poses)? And what happened?"""
        now, r = self.true_state, self.truth[act.block]
        if act.op in (Op.PICKUP, Op.UNSTACK):
            if now.below[act.block] == HELD:
                return False, "held"
            same = now.below[act.block] == before.below[act.block] and r.tilt <= TILT_DEG
            return True, "missed" if same else f"moved, {self._where(act.block)}"
        want = act.dest if act.op is Op.STACK else TABLE
        if now.below[act.block] == want and r.tilt <= TILT_DEG:
            return False, "on target"
        if now.below[act.block] == HELD:
            return True, "still held"
        return True, f"dropped, {self._where(act.block)}"

    def _where(self, c: int) -> str:
        r, b = self.truth[c], self.true_state.below[c]
        if r.status is Status.OFF_TABLE:
            return "off the table"
        if r.tilt > TILT_DEG:
            return "tilted"
        return "on the table" if b == TABLE else f"on {cube_name(b)}"

    def _draw(self, act: StackAction) -> Perturbation:
        rng, pc = self.np_random, self.perturb
        pick = act.op in (Op.PICKUP, Op.UNSTACK)
        kinds = pc.pick_kinds if pick else pc.place_kinds
        k = kinds[int(rng.integers(len(kinds)))]
        if k == "offset":
            ang, mag = rng.uniform(0, 2 * np.pi), rng.uniform(*pc.offset)
            return Perturbation("offset", offset=(mag * np.cos(ang), mag * np.sin(ang)))
        if k == "drop":
            return Perturbation("drop", drop_at=float(rng.uniform(*pc.drop_at)))
        return Perturbation("high", release_height=float(rng.uniform(*pc.release_height)))

    # --- perception and the tidy reflex ----------------------------------------------------------
    def _perceive(self) -> None:
        """The true poses (the referee's) and what the planner is shown (the same, or the
        camera's estimate), and the scene saved as this env's world."""
        edge = self.cfg.cube
        self.truth = perceive(self.scene)
        self.true_state = read_towers(self.truth, edge)
        if self.camera is None:
            self.reports, self.state = self.truth, self.true_state
        else:
            self.reports = self.camera.perceive(self.scene, self.percept_rng)
            self.state = read_towers(self.reports, edge)
            self.percepts += self.n
            self.percept_wrong += sum(
                a != b for a, b in zip(self.state.below, self.true_state.below, strict=True)
            )
        self._snap = self.scene.save()

    def unseated(self) -> list[tuple[int, str]]:
        """Clear cubes the tidy reflex should set down again, and why (``tower_tidy.py``)."""
        return unseated(self)

    def _tidy(self, arm: Arm) -> list[tuple[int, str, str]]:
        return tidy(self, arm)

    # --- the client --------------------------------------------------------------------------
    def _restore(self) -> None:
        """Make this env's world the client's state (only if another env used it since)."""
        if self._snap is None:
            raise NeuroplannerError("PandaStack: call reset() before step()")
        s = self.scene
        if s.owner is not self:
            prev = s.owner
            if isinstance(prev, PandaStack) and prev.scene is s and prev._snap is not None:
                prev._snap = s.save()
            s.restore(self._snap)
            s.owner = self
        s.recorder, s.record_every, s.probe = self.monitor, 4, self.probe

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from neuroplanner.world.panda.camera import Overlay, snapshot

        self._restore()
        return snapshot(self.scene, overlay=Overlay(grid=False))

    def close(self) -> None:
        self._snap = None
