"""``Pick(cube)`` and ``Place(x, y)`` executed as motions of the Panda.

A primitive is a few joint-space waypoints found by inverse kinematics (above the cell at the
transport height, down at the grasp height), and the arm follows the straight joint-space line
between them under position control, one target per simulator step (a smoothstep profile, so
it starts and stops at rest). Pick: open, move above, descend, close, lift. Place: move above
the cell, descend, open, retreat. A :class:`Perturbation` changes one of these motions (a
lateral grasp offset, the hand opening in transport, a release too high) and the physics
decides what follows; nothing here says whether the primitive "failed" (perception does).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from itertools import pairwise as pairs
from typing import Any

import numpy as np

from neuroplanner.world.panda.scene import ARM, ARM_FORCE, EE_LINK, FINGERS, Scene


@dataclass(frozen=True)
class MotionConfig:
    """Durations (s) and heights (m above the table) of the motions; tuned for speed in
    ``bench/bench_panda.py`` (shorter moves still grasp and place within tolerance)."""

    transport_z: float = 0.10  # grasp-target height while moving between cells
    low_approach: tuple[float, ...] = (0.075, 0.06)  # tried where transport_z is out of reach
    grasp_dz: float = 0.006  # grasp target above the cube centre: fingertips clear the rim
    release_gap: float = 0.004  # cube bottom above the table when the hand opens
    move_s: float = 0.6  # between cells, at the transport height
    descend_s: float = 0.3
    grip_s: float = 0.15
    lift_s: float = 0.3
    settle_s: float = 0.1  # after a release, for the cube to come to rest
    open_width: float = 0.022  # each finger, when open (the cube is 0.03 wide)
    grip_force: float = 40.0  # N per finger
    control_every: int = 2  # simulator steps per new joint target
    position_gain: float = 0.3
    # N: a descent stops where the hand (or the cube it holds) presses on anything harder
    # than this (the open fingers clear a cube they straddle by 7 mm, so a centred grasp
    # or a clean release touches nothing on the way down); 0 turns the guard off
    contact_limit: float = 2.0
    # N: closing fingers stop where a cube presses on the table (or anything but the hand)
    # harder than this (a cube resting flat presses with its weight, 0.5 N)
    squeeze_limit: float = 3.0
    backoff_steps: int = 4  # control periods a stopped descent goes back up before the grip


@dataclass(frozen=True)
class Perturbation:
    """How one primitive is perturbed: ``offset`` (m, grasp lateral offset in the hand frame:
    along the finger axis and across it), ``drop_at`` (fraction of the transport move at which
    the hand opens), ``release_height`` (m above the table where the cube is let go)."""

    kind: str  # "offset" | "drop" | "high"
    offset: tuple[float, float] = (0.0, 0.0)
    drop_at: float = 0.5
    release_height: float = 0.08


def top_down(pb, yaw: float) -> tuple[float, ...]:
    """Quaternion of a hand pointing down, fingers closing along world (-sin yaw, cos yaw)."""
    return tuple(pb.getQuaternionFromEuler((math.pi, 0.0, yaw)))


def grid_yaw(orn: np.ndarray, pb) -> float:
    """A cube's yaw folded into (-pi/4, pi/4]: a square is the same every quarter turn."""
    yaw = pb.getEulerFromQuaternion(orn)[2]
    return (yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4


Steps = Generator[int, None, Any]
"""A motion as a generator: it commands the arm, then yields how many simulator steps to take
before it commands again; its return value is the motion's. :func:`drive` steps one motion
alone; ``world/twopandas`` steps two arms' motions in the same physics steps."""


def drive(scene: Scene, steps: Steps) -> Any:
    """Run one motion alone: take the simulator steps it asks for; return what it returns."""
    while True:
        try:
            n = next(steps)
        except StopIteration as done:
            return done.value
        scene.step(n)


class Arm:
    """Joint position control of one simulated Panda (``robot``, default the scene's first),
    one target per control period."""

    def __init__(
        self, scene: Scene, motion: MotionConfig = MotionConfig(), robot: int | None = None
    ) -> None:
        self.scene, self.motion, self.pb = scene, motion, scene.pb
        self.robot = scene.robot if robot is None else robot
        self.finger_target = motion.open_width

    def q(self) -> np.ndarray:
        return self.scene.arm_q(self.robot)

    def hold(self) -> None:
        """Command the arm to stay where it is (motor targets are not part of a saved state)."""
        self._command(self.q())
        self._fingers(self.finger_target)

    def _command(self, q: np.ndarray) -> None:
        pb, s = self.pb, self.scene
        pb.setJointMotorControlArray(
            self.robot,
            ARM,
            pb.POSITION_CONTROL,
            targetPositions=list(q),
            forces=list(ARM_FORCE),
            positionGains=[self.motion.position_gain] * 7,
            physicsClientId=s.cid,
        )

    def _fingers(self, width: float) -> None:
        pb, s, f = self.pb, self.scene, self.motion.grip_force
        self.finger_target = width
        pb.setJointMotorControlArray(
            self.robot,
            FINGERS,
            pb.POSITION_CONTROL,
            targetPositions=[width, width],
            forces=[f, f],
            physicsClientId=s.cid,
        )

    def move(
        self,
        q_goal: np.ndarray,
        duration: float,
        open_at: float | None = None,
        guard: int | None | bool = False,
    ) -> bool:
        """Follow the joint-space line to ``q_goal`` in ``duration`` s (see :meth:`moving`).
        Returns whether a guard stopped it."""
        return bool(drive(self.scene, self.moving(q_goal, duration, open_at, guard)))

    def moving(
        self,
        q_goal: np.ndarray,
        duration: float,
        open_at: float | None = None,
        guard: int | None | bool = False,
    ) -> Steps:
        """Follow the joint-space line to ``q_goal`` in ``duration`` s; with ``open_at`` the
        hand opens when that fraction of the motion is done (a transport drop). With
        ``guard`` (the cube in the hand, or ``None`` for none; ``False``: no guard) the
        motion stops, and the arm holds where it is, as soon as the hand or that cube
        presses on something harder than ``contact_limit``. Returns whether it stopped."""
        m, dt = self.motion, self.scene.cfg.timestep
        q0 = self.q()
        n = max(1, round(duration / dt / m.control_every))
        for k in range(1, n + 1):
            s = k / n
            if open_at is not None and s >= open_at:
                self._fingers(m.open_width)
                open_at = None
            self._command(q0 + (q_goal - q0) * (3 * s * s - 2 * s * s * s))
            if guard is False or m.contact_limit <= 0:
                yield m.control_every
                continue
            for _ in range(m.control_every):  # the guard looks at every simulator step
                yield 1
                if pressing(self.scene, guard, self.robot) > m.contact_limit:
                    back = max(0.0, (k - m.backoff_steps) / n)
                    self._command(q0 + (q_goal - q0) * (3 * back * back - 2 * back**3))
                    yield m.backoff_steps * m.control_every
                    return True
        return False

    def following(
        self,
        qs: Sequence[np.ndarray],
        duration: float,
        stop: Callable[[], bool] | None = None,
    ) -> Steps:
        """Through the joint waypoints ``qs`` (a Cartesian line found by IK, say) in
        ``duration`` s: one smoothstep profile over the whole polyline, parametrised by its
        joint-space length, so the hand does not halt at each waypoint. With ``stop`` (looked
        at every simulator step) the motion ends, the arm holding where it is, once it says
        so. Returns whether it stopped."""
        m, dt = self.motion, self.scene.cfg.timestep
        pts = [self.q(), *(np.asarray(q, float) for q in qs)]
        cum = np.concatenate([[0.0], np.cumsum([np.abs(b - a).max() for a, b in pairs(pts)])])
        total = max(float(cum[-1]), 1e-9)
        n = max(1, round(duration / dt / m.control_every))
        for k in range(1, n + 1):
            s = k / n
            at = total * (3 * s * s - 2 * s * s * s)
            i = min(int(np.searchsorted(cum, at, side="right")) - 1, len(pts) - 2)
            f = (at - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
            self._command(pts[i] + (pts[i + 1] - pts[i]) * min(1.0, f))
            for _ in range(m.control_every):
                yield 1
                if stop is not None and stop():
                    self._command(self.q())
                    yield m.backoff_steps * m.control_every
                    return True
        return False

    def grip(self, width: float, duration: float, guard: bool = False) -> None:
        """Drive the fingers to ``width`` for ``duration`` s (see :meth:`gripping`)."""
        drive(self.scene, self.gripping(width, duration, guard))

    def gripping(self, width: float, duration: float, guard: bool = False) -> Steps:
        """Drive the fingers to ``width`` for ``duration`` s; with ``guard`` they stop
        closing (and hold their width) once a cube presses on the table or another body
        harder than ``squeeze_limit`` (fingers closing on a cube's top edge would push it
        into the table)."""
        self._fingers(width)
        n = max(1, round(duration / self.scene.cfg.timestep))
        for _ in range(n):
            yield 1
            if (
                guard
                and self.motion.squeeze_limit > 0
                and squeezed(self.scene) > (self.motion.squeeze_limit)
            ):
                self._fingers(self.scene.finger_q(self.robot))
                yield n // 4
                return

    def ee(self) -> np.ndarray:
        st = self.pb.getLinkState(self.robot, EE_LINK, physicsClientId=self.scene.cid)
        return np.asarray(st[4])

    def hand_yaw(self) -> float:
        st = self.pb.getLinkState(self.robot, EE_LINK, physicsClientId=self.scene.cid)
        return float(self.pb.getEulerFromQuaternion(st[5])[2])


def gripped(scene: Scene, cube: int, robot: int | None = None) -> bool:
    """Both fingers (of ``robot``, default the scene's first) touch the cube."""
    pb, c = scene.pb, scene.cid
    r = scene.robot if robot is None else robot
    return all(
        pb.getContactPoints(r, scene.cubes[cube], linkIndexA=f, physicsClientId=c) for f in FINGERS
    )


def squeezed(scene: Scene) -> float:
    """The largest normal force (N) on a cube from anything but a hand."""
    pb, c, robots = scene.pb, scene.cid, scene.robots
    force = 0.0
    for body in scene.cubes:
        for pt in pb.getContactPoints(bodyA=body, physicsClientId=c):
            if pt[2] not in robots:
                force = max(force, pt[9])
    return force


def pressing(scene: Scene, held: int | None, robot: int | None = None) -> float:
    """The largest normal force (N) of a contact of the hand (of ``robot``, default the
    scene's first) with anything but the cube ``held`` between its fingers (the other arm
    included), or of that cube with anything but the hand."""
    pb, c = scene.pb, scene.cid
    robot = scene.robot if robot is None else robot
    force = 0.0
    for pt in pb.getContactPoints(bodyA=robot, physicsClientId=c):
        if held is None or pt[2] != scene.cubes[held]:
            force = max(force, pt[9])
    if held is not None:
        for pt in pb.getContactPoints(bodyA=scene.cubes[held], physicsClientId=c):
            if pt[2] != robot:
                force = max(force, pt[9])
    return force


@dataclass(frozen=True)
class Plan:
    """Joint waypoints of one primitive: above the cell, and down at it; ``xy`` and ``yaw``
    of the hand there (for the collision check and the record)."""

    above: np.ndarray
    down: np.ndarray
    xy: tuple[float, float]
    yaw: float
    down_z: float
    via: tuple[np.ndarray, ...] = ()  # joint waypoints on the way to ``above`` (a planned path)


def transport(arm: Arm, plan: Plan, open_at: float | None = None) -> None:
    drive(arm.scene, transporting(arm, plan, open_at))


def transporting(arm: Arm, plan: Plan, open_at: float | None = None) -> Steps:
    """To ``plan.above``: the straight joint-space line, or through ``plan.via`` (each leg
    timed by its share of the joint motion; a drop opens the hand on the last leg)."""
    m = arm.motion
    legs = [*plan.via[:-1], plan.above] if plan.via else [plan.above]
    if len(legs) == 1:
        yield from arm.moving(plan.above, m.move_s, open_at=open_at)
        return
    q, span = arm.q(), []
    for w in legs:
        span.append(float(np.abs(w - q).max()))
        q = w
    total = max(sum(span), 1e-9)
    for k, w in enumerate(legs):
        last = k == len(legs) - 1
        yield from arm.moving(
            w, max(0.25, 1.5 * m.move_s * span[k] / total), open_at if last else None
        )


def execute_pick(arm: Arm, plan: Plan) -> None:
    drive(arm.scene, picking(arm, plan))


def picking(arm: Arm, plan: Plan) -> Steps:
    """Open, move above, descend, close, lift (a lateral-offset perturbation is a plan made
    for a shifted grasp point, see ``feasibility.py``)."""
    m = arm.motion
    yield from arm.gripping(m.open_width, 0.0)
    yield from transporting(arm, plan)
    yield from arm.moving(plan.down, m.descend_s, guard=None)
    yield from arm.gripping(0.0, m.grip_s, guard=True)
    yield from arm.moving(plan.above, m.lift_s)


def execute_place(arm: Arm, plan: Plan, drop_at: float | None = None) -> None:
    drive(arm.scene, placing(arm, plan, drop_at))


def placing(arm: Arm, plan: Plan, drop_at: float | None = None) -> Steps:
    """Move above the cell, descend, open, retreat. With ``drop_at`` the hand opens during
    the transport move, at that fraction of it, and the cube falls where it falls (the
    descent is then made with an open hand). A release too high is a plan whose ``down``
    waypoint is high. The descent stops on contact (of the hand with anything but the cube
    it holds, or of that cube with anything; after a drop the hand holds nothing)."""
    m = arm.motion
    held = next((i for i in range(arm.scene.n_cubes) if gripped(arm.scene, i, arm.robot)), None)
    if drop_at is not None:
        held = None
    yield from transporting(arm, plan, open_at=drop_at)
    yield from arm.moving(plan.down, m.descend_s, guard=held)
    yield from arm.gripping(m.open_width, m.grip_s / 2)
    yield from arm.moving(plan.above, m.lift_s)
    yield max(1, round(m.settle_s / arm.scene.cfg.timestep))
