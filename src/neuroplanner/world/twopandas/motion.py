"""Two Pandas on one table: the scene, both arms' motions in the same physics steps, and the
check that the two arms' planned motions keep clear of each other.

The scene is the one-arm Panda's (``world/panda/scene.py``) with two bases: the left arm at
``x = -d`` looking along +x, the right arm at ``x = +d`` turned half round, the grid centred
between them, so grid column 0 is nearest the left arm and column G - 1 nearest the right one,
as in the abstract twin (``world/twoarms``). ``d`` keeps each arm's nearest column as far from
its base as the one-arm scene's (0.27 m to the grid's edge). Between primitives an arm waits at
its own ``REST`` pose, high above its side of the table, so the arms meet only where both work.

A tick's motion is each arm's primitive (``primitives.picking`` / ``placing``, the one-arm
code) followed by the way back to rest, run as generators: :func:`lockstep` resumes each
whenever the simulator steps it asked for are done, so both arms' joint targets are set step
by step between the same ``stepSimulation`` calls (a waiting arm is held where it is). Before a
tick runs, :func:`timeline` plays each motion's commanded joint targets without physics and
:func:`clash` poses both arms of a mirror at every ``every``-th step of the two timelines
together and asks ``getClosestPoints`` whether they come within ``margin``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.world.panda.feasibility import pose_joints
from neuroplanner.world.panda.primitives import Arm, MotionConfig, Steps
from neuroplanner.world.panda.scene import Scene, SceneConfig

REST = (0.0, -0.8, 0.0, -2.7, 0.0, 1.9, math.pi / 4)  # the hand 0.31 m out, 0.35 m up
EDGE = 0.27  # m, base to the grid's near edge (the one-arm scene's: 0.52 - 0.25)


def two_panda_scene(grid: int = 10, cell: float = 0.05) -> SceneConfig:
    """The scene of two Pandas facing each other across a ``grid`` x ``grid`` grid."""
    d = grid * cell / 2 + EDGE
    return SceneConfig(
        grid=grid,
        cell=cell,
        center=(0.0, 0.0),
        table=(2 * d + 0.4, max(1.0, grid * cell + 0.5)),
        table_x0=-d - 0.2,
        bases=((-d, 0.0, 0.0), (d, 0.0, math.pi)),
        home=REST,
    )


@dataclass(frozen=True)
class ClashConfig:
    """The arm-arm check of two planned motions."""

    margin: float = 0.03  # m: closer than this counts as a collision (the arms lag targets)
    every: int = 6  # simulator steps between checked poses
    retreat_s: float = 0.5  # s, from the primitive's last pose back to rest


class DryArm(Arm):
    """An :class:`Arm` that only records the joint targets a motion commands (no physics):
    its joint angles are its last target, so a motion's timeline is its commanded path."""

    def __init__(self, arm: Arm) -> None:
        super().__init__(arm.scene, arm.motion, arm.robot)
        self.target = arm.q()
        self.finger_target = arm.finger_target

    def q(self) -> np.ndarray:
        return self.target

    def _command(self, q: np.ndarray) -> None:
        self.target = np.asarray(q, float)

    def _fingers(self, width: float) -> None:
        self.finger_target = width


Motion = Callable[[Arm], Steps]  # an arm's motion this tick, made for the arm it is given


def timeline(arm: Arm, motion: Motion) -> list[tuple[np.ndarray, float]]:
    """The commanded (joint angles, finger width) at every simulator step of ``motion``."""
    dry = DryArm(arm)
    out: list[tuple[np.ndarray, float]] = []
    for n in motion(dry):
        out += [(dry.target, dry.finger_target)] * n
    return out or [(dry.target, dry.finger_target)]


def clash(
    mirror: object,
    robots: Sequence[int],
    lines: Sequence[list[tuple[np.ndarray, float]]],
    delays: Sequence[int],
    cfg: ClashConfig,
) -> int | None:
    """The first simulator step at which the two arms of ``mirror`` (a pybullet client id),
    following ``lines`` (each begun after its ``delays`` steps, and holding its first and last
    pose before and after), come within ``margin`` of each other; None if they never do."""
    import pybullet as pb

    cid = int(mirror)  # type: ignore[call-overload]
    total = max(d + len(line) for d, line in zip(delays, lines, strict=True))
    for k in [*range(0, total, cfg.every), total - 1]:
        for robot, line, d in zip(robots, lines, delays, strict=True):
            q, w = line[min(max(k - d, 0), len(line) - 1)]
            pose_joints(pb, cid, robot, q, w)
        if pb.getClosestPoints(robots[0], robots[1], cfg.margin, physicsClientId=cid):
            return k
    return None


def lockstep(
    scene: Scene,
    motions: Sequence[Steps | None],
    delays: Sequence[int],
    on_step: Callable[[], None] | None = None,
) -> None:
    """Run the arms' motions in the same simulator steps: each motion (None: the arm holds)
    starts after its delay and is resumed whenever the steps it asked for are done;
    ``on_step`` runs after every simulator step (the arm-arm contact count)."""
    wait = [int(d) for d in delays]
    live = [m for m in motions]
    started = [False] * len(live)

    def resume(i: int) -> None:
        m = live[i]
        assert m is not None
        while True:
            try:
                n = next(m)
            except StopIteration:
                live[i] = None
                return
            if n > 0:
                wait[i] = n
                return

    for i in range(len(live)):
        if live[i] is not None and wait[i] == 0:
            started[i] = True
            resume(i)
    while any(m is not None for m in live):
        scene.step()
        if on_step is not None:
            on_step()
        for i in range(len(live)):
            if live[i] is None:
                continue
            wait[i] -= 1
            if wait[i] <= 0:
                started[i] = True
                resume(i)


def with_rest(motion: Motion, rest: np.ndarray, retreat_s: float) -> Motion:
    """``motion``, then the way back to the rest pose."""

    def run(arm: Arm) -> Steps:
        yield from motion(arm)
        yield from arm.moving(rest, retreat_s)

    return run


def arm_contacts(scene: Scene) -> int:
    """Contact points between the scene's first two robots now."""
    a, b = scene.robots[0], scene.robots[1]
    return len(scene.pb.getContactPoints(a, b, physicsClientId=scene.cid))


__all__ = [
    "REST",
    "ClashConfig",
    "DryArm",
    "MotionConfig",
    "arm_contacts",
    "clash",
    "lockstep",
    "timeline",
    "two_panda_scene",
    "with_rest",
]
