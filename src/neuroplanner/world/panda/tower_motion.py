"""The motion layer of the tower world: table spots, a place on a point (the table or another
cube's top), the whole-path check of a primitive, and a contact monitor that says whether an
executed motion touched what its check said it would not.

The planner (Blocksworld: pickup, putdown, stack, unstack) names cubes only; where a cube put
down goes is this layer's choice: the free table spot nearest to the hand (spots are a 4 x 4
lattice 15 cm apart on the grid, so the hand fits between any two towers). Everything is
planned from the simulator's poses on the motion planner's never-stepped mirror
(``feasibility.py``, ``paths.py``), as in the other Panda worlds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.feasibility import Infeasible, MotionPlanner
from neuroplanner.world.panda.paths import Carried, PathChecker
from neuroplanner.world.panda.primitives import MotionConfig, Plan, grid_yaw
from neuroplanner.world.panda.scene import EE_LINK, Scene, SceneConfig

TOWER_MOTION = MotionConfig(descend_s=0.5, lift_s=0.45)
"""Motions for towers: slower descents and lifts (from above a tower of 5 they are 0.2 m
long); the transport height is raised above the towers per primitive (``transport_height``)."""

CLEARANCE = 0.03  # m between the held cube's bottom and the tallest top on the way


def transport_height(scene: Scene, motion: MotionConfig, held: int | None) -> float:
    """The grasp target's height in transport: the motion config's, or higher where a tower
    stands taller, so that the held cube's bottom passes ``CLEARANCE`` over every cube's top.
    As low as the table allows: a cube the hand lets go of in transport (a perturbed place)
    falls from there, and from 0.24 m it flies past the tray's rim, out of reach."""
    half = scene.cfg.cube / 2
    tops = [scene.cube_pose(i)[0][2] + half for i in range(scene.n_cubes) if i != held]
    need = max(tops, default=0.0) + 2 * half + motion.grasp_dz + CLEARANCE
    return max(motion.transport_z, float(need))


TOWER_SCENE = SceneConfig(substeps=3)
"""The scene of the other Panda worlds with 3 solver substeps instead of 2: a cube released
14 cm above a tower's top (a perturbed place) meets it at 1.7 m/s, and with 2 substeps sank up
to 3.5 mm into the cube below (seed 40001); 3 substeps cost 25-57 % more CPU (two seeds)."""


@dataclass(frozen=True)
class SpotConfig:
    """The table spots: where towers stand and the executive sets a cube put down."""

    per_side: int = 3
    # m between spot centres: the hand is 0.2 m long along its fingers' axis and its bottom
    # 35 mm above the grasp point, so a tower beside a cube grasped low must stand more than
    # 0.1 m + half a cube away
    pitch: float = 0.15
    clearance: float = 0.1  # m: a spot is free when no cube centre is nearer than this

    def spots(self, scene: Scene) -> list[tuple[float, float]]:
        """The spot centres (world x, y), row by row, centred on the grid."""
        cx, cy = scene.cfg.center
        k = (self.per_side - 1) / 2
        return [
            (cx + (i - k) * self.pitch, cy + (j - k) * self.pitch)
            for i in range(self.per_side)
            for j in range(self.per_side)
        ]


def free_spots(
    scene: Scene, spots: SpotConfig, ignore: int | None, near: tuple[float, float]
) -> list[tuple[float, float]]:
    """Spots with no cube (but ``ignore``) nearer than the clearance, nearest to ``near``
    first (ties by spot order)."""
    out = []
    for k, xy in enumerate(spots.spots(scene)):
        crowded = False
        for i in range(scene.n_cubes):
            if i == ignore:
                continue
            p = scene.cube_pose(i)[0]
            if math.hypot(p[0] - xy[0], p[1] - xy[1]) < spots.clearance:
                crowded = True
                break
        if not crowded:
            out.append((math.hypot(xy[0] - near[0], xy[1] - near[1]), k, xy))
    return [xy for _, _, xy in sorted(out)]


def plan_put(
    mp: MotionPlanner,
    scene: Scene,
    cube: int,
    xy: tuple[float, float],
    bottom: float,
    hand_xyz: np.ndarray,
    hand_yaw: float,
    seed: np.ndarray,
    height: float = 0.0,
) -> Plan | Infeasible:
    """Set the held ``cube`` down with its centre over ``xy`` and its bottom at ``bottom``
    (m above the table: 0 for the table, a cube's top for a stack), square to the grid as
    ``MotionPlanner.plan_place`` does; ``height`` lifts the release (a release too high)."""
    mp.sync(scene)
    if bottom <= 1e-6:
        hits = mp.free_cell(xy, ignore=cube)
        if hits:
            return Infeasible(f"collision: the spot is taken by {hits[0]}")
    pos, orn = scene.cube_pose(cube)
    turn = -grid_yaw(orn, mp.pb)
    d = np.asarray(pos[:2]) - np.asarray(hand_xyz[:2])
    # the held cube's lowest corner, not its centre, goes to release_gap above the surface: a
    # cube held askew (after an off-centre grasp) reaches further down than half an edge
    axes_z = np.asarray(mp.pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[2]
    reach = mp.cfg.cube / 2 * float(np.abs(axes_z).sum())
    down_z = bottom + reach + mp.motion.release_gap + (hand_xyz[2] - pos[2]) + height
    plan: Plan | Infeasible = Infeasible("unreachable: no hand orientation tried")
    for alt in (0.0, math.pi / 2, -math.pi / 2):
        r = turn + alt
        c, s = math.cos(r), math.sin(r)
        aim = (xy[0] - (c * d[0] - s * d[1]), xy[1] - (s * d[0] + c * d[1]))
        yaw = (hand_yaw + r + math.pi) % (2 * math.pi) - math.pi
        plan = mp._plan(aim, down_z, [yaw], seed, ignore=cube)
        if isinstance(plan, Plan):
            return plan
    return plan


def check_path(
    scene: Scene,
    mp: MotionPlanner,
    pc: PathChecker,
    plan: Plan,
    cube: int,
    held: int | None,
    fingers: float,
) -> Plan | Infeasible:
    """The primitive's whole motion checked (as ``PandaExecutive._path``): the transport to
    above the target (the held cube carried), the descent and the way back up; a colliding
    transport gets an RRT-Connect path (``plan.via``). ``cube`` is the cube picked (``held``
    ``None``) or the one held."""
    q = scene.arm_q()
    carried: Carried | None = None
    if held is not None:
        st = scene.pb.getLinkState(scene.robot, EE_LINK, physicsClientId=scene.cid)
        carried = pc.carried(scene, held, st[4], st[5])
    mp.sync(scene)

    def restore() -> None:
        mp.sync(scene)

    way = pc.path(q, plan.above, fingers, set(), carried, restore)
    if isinstance(way, str):
        return Infeasible(way)
    legs: list[tuple[np.ndarray, np.ndarray, set[int], Carried | None]]
    if held is None:
        legs = [(plan.above, plan.down, {cube}, None), (plan.down, plan.above, {cube}, None)]
    else:
        legs = [(plan.above, plan.down, set(), carried), (plan.down, plan.above, {held}, None)]
    for a, b, ignore, c in legs:
        hit = pc.segment(a, b, fingers, ignore, c)
        restore()
        if hit:
            return Infeasible(f"collision: on the way the arm would touch {hit}")
    return replace(plan, via=tuple(way)) if len(way) > 1 else plan


class ContactMonitor:
    """Called by the scene every few simulator steps (``Scene.recorder``): notes any contact
    of the arm or hand with a cube other than those in ``allowed`` (what the command handles).
    An unperturbed command that touches another cube was infeasible though its check passed:
    it was *sent infeasible*. Also passes every ``frame_every``-th call on to ``frames``
    (a GIF's grabber), so both can share the one hook."""

    def __init__(self) -> None:
        self.allowed: set[int] | None = None  # None: not watching
        self.touched: set[int] = set()
        self.frames: object | None = None  # a callable(scene), or None
        self.frame_every = 12
        self.calls = 0

    def watch(self, allowed: set[int] | None) -> None:
        self.allowed, self.touched = allowed, set()

    def __call__(self, scene: Scene) -> None:
        self.calls += 1
        if self.allowed is not None:
            for pt in scene.pb.getContactPoints(bodyA=scene.robot, physicsClientId=scene.cid):
                if pt[2] in scene.cubes:
                    k = scene.cubes.index(pt[2])
                    if k not in self.allowed:
                        self.touched.add(k)
        if self.frames is not None and self.calls % self.frame_every == 0:
            self.frames(scene)  # type: ignore[operator]

    def what(self) -> str:
        names = ", ".join(cube_name(k) for k in sorted(self.touched))
        return f"the arm touched cube {names}" if self.touched else ""
