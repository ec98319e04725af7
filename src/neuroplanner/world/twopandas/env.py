"""``TwoPandas``: the two-arm rearrangement (``TwoArms-v0``'s spaces, info keys and rules) on two
simulated Franka Pandas facing each other across one table (PyBullet, headless).

The abstract twin (:class:`~neuroplanner.world.twoarms.TwoArmsEnv`) gives the observation, the
joint action, the reach of each arm (the split, enforced as each arm's workspace), the
applicability and conflict rules, so its expert and the learned two-arm policy drive this env
unchanged through :func:`neuroplanner.world.harness.run_episode`. Below them, the Panda world's
layers (``world/panda``): each arm's primitive planned by IK on its own mirror of the scene,
its whole path checked against the cubes, the rim and the other arm (RRT-Connect around a
colliding straight path), the two arms' motions checked against each other over time
(``motion.clash``: first together; if they would meet, one after the other, the *stagger*;
else the later arm's command is refused), then both executed in the same physics steps
(``motion.lockstep``). The failure model decides only whether an attempt is perturbed (a
grasp offset, a drop in transport, a release too high: ``PerturbConfig``); physics decides
what follows, and perception reads the cubes back into cells. A cube left tilted, stacked or
between cells is tidied by the arm that reaches it, as the one-arm executive's reflex does.

``info`` as ``TwoArms-v0``'s (``action``, ``failed``, ``inapplicable``, ``conflict``,
``disturbed``, ``is_success``, ``makespan``, ``arm_conflicts``) plus, per arm, ``infeasible``
(the motion layer's refusal, a command not executed), ``perturbation`` and ``outcome``; and
``feedback`` (per arm, a :class:`~neuroplanner.world.feedback.Feedback`: the cubes it cannot
grasp now, or the cells near bodies where it cannot set its cube down), ``staggered``,
``arm_contacts`` (simulator steps so far with a contact between the two robots), ``tidied``,
``lost`` (a cube off the table, or off the grid where no arm's grasp reaches it: the episode
ends, failed) and ``livelock``. No disturbances (``q`` must be 0).

:meth:`TwoPandas.precheck` answers, before a joint action is sent, which of its commands the
motion layer would refuse (the step's own checks, on the commanded motions; the plans are kept
for the step, which refuses exactly those): a policy that asks it first
(``twopandas/precheck.py``) sends none. ``sleeping=True`` lets cubes at rest sleep (Bullet's
deactivation, woken by any contact: about a sixth less CPU), but it makes an episode depend on
the episodes the env ran before it (the deactivation state outlives ``reset``) and changes some
episodes' physics, so it is off by default.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import AttemptTracker, FailureModel, Primitive, Task
from neuroplanner.world.feedback import Feedback
from neuroplanner.world.panda import require_pybullet
from neuroplanner.world.panda.executive import (
    FULL_OPEN,
    TIDY,
    PerturbConfig,
    checked_path,
    draw_perturbation,
    plan_primitive,
)
from neuroplanner.world.panda.feasibility import Infeasible, motion_planner
from neuroplanner.world.panda.paths import PathChecker
from neuroplanner.world.panda.perception import Status, held_by_hand, perceive, settled_on
from neuroplanner.world.panda.primitives import (
    Arm,
    MotionConfig,
    Perturbation,
    Plan,
    picking,
    placing,
)
from neuroplanner.world.panda.rearrange_env import REJECT_DRAWS, spaced, spaced_task
from neuroplanner.world.panda.scene import shared_scene
from neuroplanner.world.rearrange import check_task, random_task
from neuroplanner.world.twoarms.env import TwoArmsEnv, to_joint
from neuroplanner.world.twoarms.rules import (
    ARMS,
    LEFT,
    RIGHT,
    ArmAction,
    JointAction,
    Op,
    TwoArmState,
    conflict,
)
from neuroplanner.world.twopandas.motion import (
    ClashConfig,
    Motion,
    arm_contacts,
    clash,
    lockstep,
    timeline,
    two_panda_scene,
    with_rest,
)

ENV_ID = "neuroplanner/TwoPandas-v0"
LIVELOCK = 6  # the same joint action from the same state this often: no progress


@dataclass(frozen=True)
class _Schedule:
    """When each arm starts (simulator steps), whether they go one after the other, the
    commands refused for meeting the other arm, and each arm's planned steps."""

    delays: tuple[int, int]
    staggered: bool
    refused: dict[int, str]
    steps: tuple[int, int]


@dataclass(frozen=True)
class _Verdict:
    """A joint action checked in one state: the arms' checked plans, their schedule, and per
    arm why its command would be refused (None: it runs, or asks for no motion)."""

    plans: dict[int, Plan]
    schedule: _Schedule
    refused: tuple[str | None, str | None]


class TwoPandas(TwoArmsEnv):
    """Two Pandas rearrange ``cubes`` cubes on a ``grid`` x ``grid`` grid (see the module)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        cubes: int = 4,
        grid: int = 10,
        split: float = 0.6,
        p: float = 0.2,
        q: float = 0.0,
        max_steps: int | None = None,
        render_mode: str | None = None,
        motion: MotionConfig | None = None,
        perturb: PerturbConfig | None = None,
        clash_check: ClashConfig | None = None,
        feedback: bool = True,
        tidy_rounds: int = 3,
        livelock: int = LIVELOCK,
        sleeping: bool = False,
    ) -> None:
        require_pybullet()
        # the abstract twin's table, budget and spaces; the failure model is this env's own (its
        # reset reads it and its tick draws it), as each Panda env keeps its own
        super().__init__(cubes, grid, split, 0.0, q, max_steps, None)
        self.default_p = FailureModel(p).p
        if self.default_q > 0:
            raise NeuroplannerError("the two-Panda world has no disturbances: use q 0")
        self.render_mode = render_mode
        self.cfg = two_panda_scene(grid)
        self.motion = motion or MotionConfig()
        self.perturb = perturb or PerturbConfig()
        self.clash_cfg = clash_check or ClashConfig()
        self.with_feedback, self.tidy_rounds, self.livelock = feedback, tidy_rounds, livelock
        self.sleeping = sleeping
        self.scene = shared_scene(self.cfg, cubes)
        self.planners = [motion_planner(self.cfg, cubes, self.motion, arm=k) for k in (0, 1)]
        self.paths = [PathChecker(mp) for mp in self.planners]
        self.arms = [Arm(self.scene, self.motion, robot=r) for r in self.scene.robots]
        self.rest = np.asarray(self.cfg.home)
        self._snap: Any = None
        self._forget()

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict]:
        """Options: ``task`` (a :class:`Task`), ``p`` / ``failures`` (a failure model applied
        to each arm's attempts)."""
        gym.Env.reset(self, seed=seed)
        options = options or {}
        task = options.get("task") or self._random_task()
        if task.n_cubes != self.n_cubes:
            raise NeuroplannerError(
                f"the task has {task.n_cubes} cubes but this env was made for {self.n_cubes}: "
                "make the env with cubes=N"
            )
        check_task(self.domain.table, task)
        self.task = task
        self.failures = options.get("failures") or FailureModel(options.get("p", self.default_p))
        self.trackers = (AttemptTracker(), AttemptTracker())
        self.t = self.conflicts = self.contact_steps = self.infeasible_commands = 0
        self.staggers = self.primitive_failures = 0
        self.lost = False
        self._forget()
        self.visits: dict[tuple[TwoArmState, JointAction], int] = {}
        s = self.scene
        s.layout(task.start)
        self._let_sleep()
        s.owner = self
        for arm in self.arms:
            arm.finger_target = self.motion.open_width
            arm.hold()
        s.step(5)
        self._perceive()
        self._save()
        ok = self._solved()
        info: dict[str, Any] = {"is_success": ok, "makespan": 0, "arm_conflicts": 0}
        info["arm_contacts"] = 0
        info["feedback"] = self.feedback() if self.with_feedback else None
        return self._obs(first=True), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict]:
        assert self.task is not None, "call reset() first"
        joint = to_joint(action)
        start = self.state
        info: dict[str, Any] = {
            "action": joint,
            "failed": [False, False],
            "inapplicable": [None, None],
            "infeasible": [None, None],
            "perturbation": [None, None],
            "outcome": [None, None],
            "conflict": conflict(joint),
            "disturbed": None,
            "staggered": False,
            "tidied": [],
            "livelock": None,
        }
        key = (start, joint)
        sent = self.visits.get(key, 0) + 1
        if sent >= self.livelock:
            info["livelock"] = f"no progress: {joint} sent {sent} times from the same state"
        elif info["conflict"] is not None:
            self.conflicts += 1  # counted, never executed
        else:
            self._restore()
            self._tick(start, joint, info)
            self._save()
            self._forget()
        if info["livelock"] is None and not any(info["perturbation"]):
            self.visits[key] = sent
        self.t += 1
        ok = self._solved()
        info.update(is_success=ok, makespan=self.t, arm_conflicts=self.conflicts)
        info.update(arm_contacts=self.contact_steps, lost=self.lost)
        info["feedback"] = self.feedback() if self.with_feedback and not self.lost else None
        terminated = ok or self.lost or info["livelock"] is not None
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(first=False), float(ok), terminated, truncated, info

    @staticmethod
    def tally(extras: dict[str, float], info: dict[str, Any]) -> None:
        """The abstract twin's counts, plus infeasible commands (per arm), staggered ticks and
        the simulator steps with the two robots in contact."""
        TwoArmsEnv.tally(extras, info)
        extras["infeasible"] = extras.get("infeasible", 0) + sum(
            w is not None for w in info["infeasible"]
        )
        extras["staggered"] = extras.get("staggered", 0) + bool(info["staggered"])
        extras["arm_contacts"] = int(info["arm_contacts"])

    def render(self) -> Any:
        if self.render_mode != "rgb_array" or self.task is None:
            return None
        from neuroplanner.world.panda.camera import Overlay, snapshot
        from neuroplanner.world.twopandas.movie import VIEW

        self._restore()
        ov = Overlay(goals=tuple(self.task.goal), buffer=None)
        return snapshot(self.scene, overlay=ov, view=VIEW)

    # --- one tick --------------------------------------------------------------------------------
    def precheck(self, action: Any) -> list[str | None]:
        """The motion layer's verdict on ``action`` in the current state, before it is sent:
        per arm, why the command would be refused (no IK, a collision on its path, its motion
        meeting the other arm's), else None (it would run, or it asks for no motion: a Wait,
        a command the rules refuse, a conflict). The checked plans are kept for the step,
        which refuses exactly these commands, whatever perturbation it draws (the view of a
        pre-checking policy: ``twopandas/precheck.py``)."""
        assert self.task is not None, "call reset() first"
        joint = to_joint(action)
        if conflict(joint) is not None:
            return [None, None]
        self._restore()
        return list(self._verdict(joint).refused)

    def _checked(self, arm: int, act: ArmAction) -> Plan | Infeasible:
        """The arm's commanded (unperturbed) primitive planned and path-checked, once per
        state (the cache is emptied whenever the world may have changed)."""
        key = (arm, act)
        if key not in self._plans:
            self._plans[key] = self._plan(arm, act, None)
        return self._plans[key]

    def _verdict(self, joint: JointAction) -> _Verdict:
        """Both arms' commanded primitives checked alone and against each other (cached)."""
        if joint in self._verdicts:
            return self._verdicts[joint]
        why: list[str | None] = [None, None]
        plans: dict[int, Plan] = {}
        for arm in (LEFT, RIGHT):
            act = joint[arm]
            if act.kind is Op.WAIT or self.domain.inapplicable(self.state, arm, act) is not None:
                continue
            plan = self._checked(arm, act)
            if isinstance(plan, Infeasible):
                why[arm] = str(plan)
            else:
                plans[arm] = plan
        motions = {a: self._motion(joint[a].one_arm(), p, None) for a, p in plans.items()}
        sched = self._schedule(motions)
        for a, w in sched.refused.items():
            why[a] = w
            del plans[a]
        v = _Verdict(plans, sched, (why[0], why[1]))
        self._verdicts[joint] = v
        return v

    def _forget(self) -> None:
        """The world may have changed: no checked plan or verdict holds any more."""
        self._plans: dict[tuple[int, ArmAction], Plan | Infeasible] = {}
        self._verdicts: dict[JointAction, _Verdict] = {}

    def _tick(self, start: TwoArmState, joint: JointAction, info: dict[str, Any]) -> None:
        """Check each arm's primitive and the two motions against each other (the verdict,
        as :meth:`precheck` gives it), draw the perturbations, run both motions in the same
        physics steps, and read the result back. A perturbed motion that its own path check
        or the other arm's motion refuses is replaced by the commanded one (as
        ``plan_primitive`` keeps the commanded grasp where the perturbed one has no IK): a
        command is refused only when its commanded motion is."""
        v = self._verdict(joint)
        runs: dict[int, tuple[Any, Any, Perturbation | None, Plan]] = {}
        for arm in (LEFT, RIGHT):
            act = joint[arm]
            if act.kind is Op.WAIT:
                continue
            if (why := self.domain.inapplicable(start, arm, act)) is not None:
                info["inapplicable"][arm] = why
                continue
            one = act.one_arm()
            att = self.trackers[arm].next(self.t, one)
            perturbed = self.failures.fails(att, self.np_random)
            pert = draw_perturbation(self.np_random, self.perturb, one.kind) if perturbed else None
            refused = v.refused[arm]
            if refused is not None:
                self._refuse(arm, att, refused, info)
                continue
            plan = v.plans[arm]
            if pert is not None:
                alt = self._plan(arm, act, pert)
                plan = alt if isinstance(alt, Plan) else plan
            runs[arm] = (one, att, pert, plan)
        motions: dict[int, Motion] = {a: self._motion(r[0], r[3], r[2]) for a, r in runs.items()}
        sched = v.schedule
        if any(r[2] is not None for r in runs.values()):
            sched = self._schedule(motions)
            if sched.refused:  # the perturbed motions would meet: the commanded ones run
                runs = {a: (r[0], r[1], None, v.plans[a]) for a, r in runs.items()}
                motions = {a: self._motion(r[0], r[3], None) for a, r in runs.items()}
                sched = v.schedule
        for arm, r in runs.items():
            info["perturbation"][arm] = r[2].kind if r[2] is not None else None
        self.motion_steps = list(sched.steps)
        if sched.staggered:
            info["staggered"] = True
            self.staggers += 1
        for each in self.arms:
            each.hold()
        gens = [motions[a](self.arms[a]) if a in motions else None for a in (LEFT, RIGHT)]
        lockstep(self.scene, gens, sched.delays, on_step=self._count_contacts)
        for arm, (one, _, _, _) in runs.items():
            held = start.held[arm]
            if one.kind is Primitive.PLACE and held is not None:
                robot = self.scene.robots[arm]
                if held_by_hand(self.scene, held, robot):  # wedged askew: open fully, once
                    a = self.arms[arm]
                    a.grip(FULL_OPEN, self.motion.grip_s)
                    self.scene.step(round(self.motion.settle_s / self.cfg.timestep))
        self._perceive()
        for arm, (one, att, _, _) in runs.items():
            fail, outcome = self._judge(arm, one, start)
            self.trackers[arm].record(att, fail)
            self.primitive_failures += fail
            info["failed"][arm], info["outcome"][arm] = fail, outcome
        info["tidied"] = self._tidy()
        # lost: a cube fell off the table, or lies where no arm's grasp reaches (flung over
        # the rim toward a base): the task can no longer be done
        out = {c for c, _, after in info["tidied"] if after.startswith("not tidied: unreach")}
        self.lost = bool(out) or any(r.status is Status.OFF_TABLE for r in self.truth)

    def _refuse(self, arm: int, att: Any, why: str, info: dict[str, Any]) -> None:
        info["infeasible"][arm] = why
        info["perturbation"][arm] = None
        self.infeasible_commands += 1
        self.trackers[arm].record(att, True)

    def _plan(self, arm: int, act: ArmAction, pert: Perturbation | None) -> Plan | Infeasible:
        """The arm's primitive planned and its whole path checked on its own mirror."""
        one, held = act.one_arm(), self.state.held[arm]
        a = self.arms[arm]
        plan = plan_primitive(self.planners[arm], self.scene, one, held, a, pert)
        if isinstance(plan, Infeasible):
            return plan
        cube = one.cube if one.kind is Primitive.PICK else held
        return checked_path(self.paths[arm], self.scene, plan, cube, held, a)

    def _motion(self, one: Any, plan: Plan, pert: Perturbation | None) -> Motion:
        if one.kind is Primitive.PICK:
            return with_rest(partial(picking, plan=plan), self.rest, self.clash_cfg.retreat_s)
        drop = pert.drop_at if pert is not None and pert.kind == "drop" else None
        go = partial(placing, plan=plan, drop_at=drop)
        return with_rest(go, self.rest, self.clash_cfg.retreat_s)

    def _schedule(self, motions: dict[int, Motion]) -> _Schedule:
        """The arms' start delays: both at once if their motions keep clear of each other,
        else one after the other (the left first, then the right first), else the left arm
        alone (the right's command refused), else neither (the refused arms' reasons)."""
        hold = {a: [(self.arms[a].q(), self.arms[a].finger_target)] for a in (LEFT, RIGHT)}
        lines = {a: timeline(self.arms[a], m) for a, m in motions.items()}
        line = [lines.get(a, hold[a]) for a in (LEFT, RIGHT)]
        steps = (len(line[0]), len(line[1]))  # each arm's planned simulator steps
        mp = self.planners[LEFT]
        robots, cid = (mp.robot, mp.others[0]), mp.cid
        if clash(cid, robots, line, (0, 0), self.clash_cfg) is None:
            return _Schedule((0, 0), False, {}, steps)
        if len(motions) == 2:
            for delays in ((0, len(line[0])), (len(line[1]), 0)):
                if clash(cid, robots, line, delays, self.clash_cfg) is None:
                    return _Schedule(delays, True, {}, steps)
        refused: dict[int, str] = {}
        for arm in sorted(motions, reverse=True):  # refuse the right arm's first
            other = 1 - arm
            line[arm] = hold[arm]
            refused[arm] = f"collision: {ARMS[arm]} arm's motion would touch the {ARMS[other]} arm"
            if clash(cid, robots, line, (0, 0), self.clash_cfg) is None:
                break
        return _Schedule((0, 0), False, refused, steps)

    def _count_contacts(self) -> None:
        if arm_contacts(self.scene):
            self.contact_steps += 1

    # --- perception and the referee ------------------------------------------------------------
    def _perceive(self) -> None:
        s = self.scene
        self.truth = perceive(s)
        held: list[int | None] = [
            next(
                (
                    r.cube
                    for r in self.truth
                    if r.status is Status.HELD and held_by_hand(s, r.cube, b)
                ),
                None,
            )
            for b in s.robots
        ]
        pos = tuple(
            None if r.status is Status.HELD else (float(r.cell[0]), float(r.cell[1]))
            for r in self.truth
        )
        self.state = TwoArmState(pos, (held[0], held[1]))

    def _solved(self) -> bool:
        assert self.task is not None
        return all(settled_on(r, g) for r, g in zip(self.truth, self.task.goal, strict=True))

    def _judge(self, arm: int, one: Any, before: TwoArmState) -> tuple[bool, str]:
        """Did the arm's primitive do what was asked? And what did perception see after it?"""
        if one.kind is Primitive.PICK:
            if self.state.held[arm] == one.cube:
                return False, "held"
            r = self.truth[one.cube]
            p = before.positions[one.cube]
            same = p is not None and r.cell == (int(p[0]), int(p[1]))
            return True, "missed" if same and r.status is Status.ON_CELL else f"moved, {r.status}"
        cube = before.held[arm]
        assert cube is not None
        r = self.truth[cube]
        if settled_on(r, one.target):
            return False, "on target" if r.status is Status.ON_CELL else "on target, off-centre"
        if r.status is Status.HELD:
            return True, "still held"
        return True, f"dropped, {'other cell' if r.status is Status.ON_CELL else r.status}"

    def _tidy(self) -> list[tuple[int, str, str]]:
        """A cube perception finds not flat on one cell is picked up, alone, by an empty-handed
        arm that reaches its cell, and set on the nearest free cell that arm reaches, at most
        ``tidy_rounds`` times (the one-arm executive's reflex, per arm)."""
        done: list[tuple[int, str, str]] = []
        for _ in range(self.tidy_rounds):
            messy = [r for r in self.truth if r.status in TIDY]
            if not messy:
                break
            r = messy[0]
            arms = [
                a
                for a in self.domain.arms_reaching((float(r.cell[0]), float(r.cell[1])))
                if self.state.held[a] is None
            ]
            if not arms:
                done.append((r.cube, str(r.status), "not tidied: no free arm reaches it"))
                break
            arm = arms[0]
            a, mp = self.arms[arm], self.planners[arm]
            plan = mp.plan_pick(self.scene, r.cube, a.q())
            if isinstance(plan, Infeasible):
                done.append((r.cube, str(r.status), f"not tidied: {plan}"))
                break
            self._alone(arm, with_rest(partial(picking, plan=plan), self.rest, 0.5))
            self._perceive()
            if self.state.held[arm] == r.cube:
                self._tidy_place(arm, r.cube, r.xyz)
            done.append((r.cube, str(r.status), str(self.truth[r.cube].status)))
        return done

    def _tidy_place(self, arm: int, cube: int, xyz: tuple[float, float, float]) -> None:
        g, s = self.domain.grid, self.scene
        a, mp = self.arms[arm], self.planners[arm]
        taken = {p for p in self.state.positions if p is not None}
        cells = sorted(
            (
                (float(i), float(j))
                for i in range(g)
                for j in range(g)
                if self.domain.reaches(arm, (i, j)) and (float(i), float(j)) not in taken
            ),
            key=lambda c: (np.hypot(*np.subtract(s.cell_xy(c), xyz[:2])), c),
        )
        for cell in cells[:12]:
            plan = mp.plan_place(s, cube, cell, a.ee(), a.hand_yaw(), a.q())
            if isinstance(plan, Plan):
                self._alone(arm, with_rest(partial(placing, plan=plan), self.rest, 0.5))
                break
        self._perceive()

    def _alone(self, arm: int, motion: Motion) -> None:
        """One arm's motion while the other holds (the tidy reflex, kept off the clock)."""
        for a in self.arms:
            a.hold()
        gens = [motion(self.arms[arm]) if k == arm else None for k in (LEFT, RIGHT)]
        lockstep(self.scene, gens, (0, 0), on_step=self._count_contacts)

    # --- feedback --------------------------------------------------------------------------------
    def feedback(self) -> list[Feedback]:
        """Per arm: with the hand empty, the cubes in its reach it cannot grasp now; with a
        cube in the hand, the cells in its reach within one cell of a cube where it cannot
        set it down now (elsewhere the open hand is a cell's width from everything)."""
        self._restore()
        s, g = self.scene, self.domain.grid
        off = {r.cube for r in self.truth if r.status in TIDY}
        out = []
        for arm in (LEFT, RIGHT):
            a, mp = self.arms[arm], self.planners[arm]
            held = self.state.held[arm]
            if held is None:
                bad = {
                    i
                    for i, p in enumerate(self.state.positions)
                    if p is not None
                    and self.domain.reaches(arm, p)
                    and isinstance(mp.plan_pick(s, i, a.q()), Infeasible)
                }
                out.append(Feedback.of((), bad, off))
                continue
            near = {
                (x + dx, y + dy)
                for p in self.state.positions
                if p is not None
                for x, y in [(int(p[0]), int(p[1]))]
                for dx in (-1, 0, 1)
                for dy in (-1, 0, 1)
            }
            cells = {
                c
                for c in sorted(near)
                if 0 <= c[0] < g
                and 0 <= c[1] < g
                and self.domain.reaches(arm, c)
                and isinstance(
                    mp.plan_place(s, held, (float(c[0]), float(c[1])), a.ee(), a.hand_yaw(), a.q()),
                    Infeasible,
                )
            }
            out.append(Feedback.of(cells, (), off))
        return out

    # --- the client's state --------------------------------------------------------------------
    def _save(self) -> None:
        self._snap = self.scene.save()

    def _restore(self) -> None:
        """Make this env's world the client's physics state (another env may have used it)."""
        if self.scene.owner is not self:
            if self._snap is None:
                raise NeuroplannerError("TwoPandas: call reset() before step()")
            self.scene.restore(self._snap)
            self._let_sleep()
            self.scene.owner = self
            for a in self.arms:
                a.hold()

    def _let_sleep(self) -> None:
        """With ``sleeping``: let Bullet put a cube that has stayed at rest (2 s below its sleep
        threshold) to sleep until something touches it (its island woken by any contact with a
        moving body), so the solver skips the cubes nobody is handling. Not history-free: the
        deactivation state outlives a reset (an episode then depends on the ones before)."""
        if not self.sleeping:
            return
        s = self.scene
        for body in s.cubes:
            s.pb.changeDynamics(
                body,
                -1,
                activationState=s.pb.ACTIVATION_STATE_ENABLE_SLEEPING,
                physicsClientId=s.cid,
            )

    def _random_task(self) -> Task:
        """A random task whose start, goal and buffer cells are never side by side (the
        one-arm Panda world's spaced tasks): by rejection, else built cell by cell."""
        dom = self.domain.table
        for _ in range(REJECT_DRAWS if self.n_cubes <= 8 else 0):
            task = random_task(dom, self.n_cubes, self.np_random)
            if spaced(task):
                return task
        return spaced_task(dom, self.n_cubes, self.np_random)


__all__ = ["ENV_ID", "RIGHT", "TwoPandas"]
