"""Motion-planner feasibility (thesis §5): can this primitive be executed, and how?

Before a primitive runs, its waypoints are found by inverse kinematics that must converge
(checked by forward kinematics), and the hand at its lowest pose is checked with
``getClosestPoints`` against the table's other contents: the other cubes and the obstacles.
When no grasp at a cube's centre is feasible, a few off-centre ones are tried: a cube just past
the top-down reach (flung off the grid into a far corner of the tray) is grasped a few mm
nearer the base (``CheckConfig.reach_shifts``), a cube whose neighbour the open hand would
touch with the hand moved a few mm along its closing axis (``CheckConfig.clear_shifts``).
The check runs on a kinematic copy of the scene in a separate client that is never stepped
(a mirror of the arm and the bodies' current poses), so checking moves nothing in the
simulation. A command that fails the check is not executed; its reason comes back as feedback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.primitives import MotionConfig, Plan, grid_yaw, top_down
from neuroplanner.world.panda.scene import (
    ARM,
    EE_LINK,
    FINGERS,
    HOME,
    PANDA_URDF,
    PARK,
    Scene,
    SceneConfig,
    rim_boxes,
)

UNREACH = "unreachable: inverse kinematics does not converge"


@dataclass(frozen=True)
class CheckConfig:
    ik_iterations: int = 6  # rounds of IK, each seeded with the last solution
    ik_tol: float = 0.004  # m (plus 0.05 m per radian): farther means IK did not converge
    margin: float = 0.002  # m: closer than this to another body counts as a collision
    # m: grasp points nearer the base, tried when no grasp at a cube's centre is in reach (a
    # cube flung into a far corner of the tray lies past the hand's top-down reach, 0.803 m
    # from the base; the pads still hold a face grasped this far off its centre)
    reach_shifts: tuple[float, ...] = (0.004, 0.008)
    # m: grasp points moved along the fingers' closing axis, tried when every grasp at a
    # cube's centre would touch a neighbour (the open fingers clear the cube's faces by 7 mm;
    # with 3 left the hand still closes on it, and centres it, moving it that far)
    clear_shifts: tuple[float, ...] = (0.002, 0.004)


@dataclass(frozen=True)
class Infeasible:
    """Why a command cannot be executed."""

    reason: str

    def __str__(self) -> str:
        return self.reason


class MotionPlanner:
    """IK, FK and collision checks on a never-stepped mirror of a :class:`Scene`."""

    def __init__(
        self,
        cfg: SceneConfig,
        n_cubes: int,
        motion: MotionConfig | None = None,
        check: CheckConfig | None = None,
        arm: int = 0,
    ) -> None:
        import pybullet as pb
        import pybullet_data

        self.pb, self.cfg, self.arm = pb, cfg, arm
        self.motion, self.check = motion or MotionConfig(), check or CheckConfig()
        self.cid = c = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        # every Panda of the scene; this mirror plans for ``cfg.bases[arm]``, the others are
        # bodies to keep clear of, posed as the simulation's (``sync``, ``pose_other``)
        robots = [
            pb.loadURDF(
                PANDA_URDF,
                (bx, by, 0),
                pb.getQuaternionFromEuler((0, 0, byaw)),
                useFixedBase=True,
                physicsClientId=c,
            )
            for bx, by, byaw in cfg.bases
        ]
        self.robot = robots[arm]
        self.others = [r for k, r in enumerate(robots) if k != arm]
        self.base_xy = (cfg.bases[arm][0], cfg.bases[arm][1])
        self.base_yaw = cfg.bases[arm][2]  # a top-down grasp turned half round is the same
        info = [pb.getJointInfo(self.robot, j, physicsClientId=c) for j in ARM]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.ranges = list(self.upper - self.lower)
        h, ho = cfg.cube / 2, cfg.obstacle / 2
        self.cubes = [self._box((h, h, h)) for _ in range(n_cubes)]
        self.obstacles = [
            self._box((ho, ho, cfg.obstacle_height / 2)) for _ in range(cfg.max_obstacles)
        ]
        self.live_obstacles = list(enumerate(self.obstacles))  # those not parked (``sync``)
        self.rims = []
        for half, pos in rim_boxes(cfg):
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
            self.rims.append(int(pb.createMultiBody(0.0, col, -1, pos, physicsClientId=c)))
        self.probe = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(h, h, h), physicsClientId=c)

    def _box(self, half: tuple[float, float, float]) -> int:
        pb, c = self.pb, self.cid
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        return int(pb.createMultiBody(0.0, col, -1, PARK, physicsClientId=c))

    # --- mirror ----------------------------------------------------------------------------------
    def sync(self, scene: Scene) -> None:
        """Copy the bodies' current poses from the simulation into the mirror."""
        pb = self.pb
        for src, dst in zip(
            [*scene.cubes, *scene.obstacles], [*self.cubes, *self.obstacles], strict=True
        ):
            pos, orn = pb.getBasePositionAndOrientation(src, physicsClientId=scene.cid)
            pb.resetBasePositionAndOrientation(dst, pos, orn, physicsClientId=self.cid)
        mine = scene.robots[self.arm]
        for src, dst in zip([r for r in scene.robots if r != mine], self.others, strict=True):
            self.pose_other(dst, scene.arm_q(src), scene.finger_q(src))
        # the obstacles in use; a parked one (far below the table) is near nothing
        self.live_obstacles = [
            (k, b)
            for k, b in enumerate(self.obstacles)
            if pb.getBasePositionAndOrientation(b, physicsClientId=self.cid)[0][2] > PARK[2] / 2
        ]

    def pose_other(self, robot: int, q: np.ndarray, fingers: float) -> None:
        """Pose another arm of the mirror (one of ``others``)."""
        pose_joints(self.pb, self.cid, robot, q, fingers)

    def _set(self, q: np.ndarray, fingers: float | None = None) -> None:
        """Pose the mirror arm. The fingers are always set too: pybullet's IK iterates over
        every movable joint, so a finger left where the last check put it would make IK,
        and with it the episode, depend on history."""
        w = self.motion.open_width if fingers is None else fingers
        pose_joints(self.pb, self.cid, self.robot, q, w)

    # --- kinematics ------------------------------------------------------------------------------
    def ik(
        self, pos: tuple[float, float, float], yaw: float, seed: np.ndarray
    ) -> np.ndarray | None:
        """Arm angles with the grasp target at ``pos``, hand down at ``yaw``; ``None`` when IK
        does not converge within ``ik_tol`` or leaves the joint limits (tried from ``seed``,
        then from the home pose, since IK near a joint limit may stall)."""
        for start in (seed, np.asarray(HOME)):
            q = self._ik_from(pos, yaw, np.asarray(start, float))
            if q is not None:
                return q
        return None

    def _ik_from(
        self, pos: tuple[float, float, float], yaw: float, seed: np.ndarray
    ) -> np.ndarray | None:
        return self.ik_pose(pos, top_down(self.pb, yaw), seed)

    def ik_pose(
        self, pos: tuple[float, float, float], orn: tuple[float, ...], seed: np.ndarray
    ) -> np.ndarray | None:
        """Arm angles with the grasp target at ``pos`` and the hand at orientation ``orn``
        (a quaternion; a push tilts the hand), from ``seed`` only; ``None`` as :meth:`ik`."""
        pb, c = self.pb, self.cid
        self._set(seed)
        q = seed
        for _ in range(self.check.ik_iterations):
            sol = pb.calculateInverseKinematics(
                self.robot,
                EE_LINK,
                pos,
                orn,
                list(self.lower),
                list(self.upper),
                self.ranges,
                list(HOME),
                maxNumIterations=100,
                residualThreshold=1e-5,
                physicsClientId=c,
            )
            q = np.asarray(sol[:7])
            self._set(q)
            if self._error(pos, orn) <= self.check.ik_tol / 4:
                break
        if np.any(q < self.lower - 1e-3) or np.any(q > self.upper + 1e-3):
            return None
        return q if self._error(pos, orn) <= self.check.ik_tol else None

    def _error(self, pos: tuple[float, float, float], orn: tuple[float, ...]) -> float:
        pb, c = self.pb, self.cid
        st = pb.getLinkState(self.robot, EE_LINK, computeForwardKinematics=True, physicsClientId=c)
        d = float(np.linalg.norm(np.asarray(st[4]) - np.asarray(pos)))
        dq = pb.getDifferenceQuaternion(st[5], orn)
        return d + 0.05 * 2 * math.acos(min(1.0, abs(dq[3])))

    def ee(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the grasp target's position for arm angles ``q``."""
        self._set(q)
        st = self.pb.getLinkState(
            self.robot, EE_LINK, computeForwardKinematics=True, physicsClientId=self.cid
        )
        return np.asarray(st[4])

    def collisions(self, q: np.ndarray, fingers: float, ignore: int | None) -> list[str]:
        """Names of the bodies the arm (with open fingers) comes within ``margin`` of."""
        self._set(q, fingers)
        pb, c, m = self.pb, self.cid, self.check.margin
        named = [(f"cube {cube_name(i)}", b) for i, b in enumerate(self.cubes) if i != ignore]
        named += [(f"obstacle {k}", b) for k, b in self.live_obstacles]
        named += [("the rim", b) for b in self.rims]
        named += [("the other arm", b) for b in self.others]
        return [n for n, b in named if pb.getClosestPoints(self.robot, b, m, physicsClientId=c)]

    def free_cell(self, xy: tuple[float, float], ignore: int | None) -> list[str]:
        """Bodies that a cube set down at ``xy`` would touch (the cell is not clear)."""
        pb, c, cfg = self.pb, self.cid, self.cfg
        h = cfg.cube / 2
        shape = self.probe
        named = [(f"cube {cube_name(i)}", b) for i, b in enumerate(self.cubes) if i != ignore]
        named += [(f"obstacle {k}", b) for k, b in self.live_obstacles]
        hits = []
        for n, b in named:
            pts = pb.getClosestPoints(
                bodyA=-1,
                bodyB=b,
                distance=self.check.margin,
                collisionShapeA=shape,
                collisionShapePositionA=(xy[0], xy[1], h + 0.001),
                physicsClientId=c,
            )
            if pts:
                hits.append(n)
        return hits

    # --- primitive plans -------------------------------------------------------------------------
    def _plan(
        self,
        xy: tuple[float, float],
        down_z: float,
        yaws: list[float],
        seed: np.ndarray,
        ignore: int | None,
    ) -> Plan | Infeasible:
        m = self.motion
        why = UNREACH
        for yaw in yaws:
            down = None
            for z in (m.transport_z, *m.low_approach):  # lower near the base, where needed
                above = self.ik((xy[0], xy[1], z), yaw, seed)
                down = None if above is None else self.ik((xy[0], xy[1], down_z), yaw, above)
                if down is not None:
                    break
            if above is None or down is None:
                continue
            hits = self.collisions(down, m.open_width, ignore)
            if hits:
                why = f"collision: the hand would touch {hits[0]}"
                continue
            return Plan(above, down, xy, yaw, down_z)
        return Infeasible(why)

    def plan_pick(
        self, scene: Scene, cube: int, seed: np.ndarray, shift: tuple[float, float] = (0.0, 0.0)
    ) -> Plan | Infeasible:
        """A top-down grasp of ``cube`` at its perceived pose, fingers across one pair of
        faces (either pair, the first that is reachable and collision-free). ``shift`` (m, in
        the hand frame: along the finger axis, across it) moves the grasp point off-centre."""
        self.sync(scene)
        pos, orn = scene.cube_pose(cube)
        if pos[2] < -0.01 or not scene.on_table(pos[0], pos[1]):
            return Infeasible("unreachable: the cube is off the table")
        base = grid_yaw(orn, self.pb)
        yaws = [base, base + (math.pi / 2 if base <= 0 else -math.pi / 2)]
        yaws = [w + self.base_yaw for w in yaws]  # as the arm faces (its wrist's range)
        # a tilted cube is held by the pair of faces that stay upright: the fingers close
        # along its most nearly horizontal axis (for a cube flat on the table both pairs are
        # upright and the order stays as it was)
        axes = np.asarray(self.pb.getMatrixFromQuaternion(orn)).reshape(3, 3).T
        yaws.sort(key=lambda w: round(_closing_tilt(axes, w), 3))
        if shift != (0.0, 0.0):
            yaws = yaws[:1]
            c, s = math.cos(base), math.sin(base)
            xy = (
                pos[0] - s * shift[0] + c * shift[1],
                pos[1] + c * shift[0] + s * shift[1],
            )
        else:
            xy = (float(pos[0]), float(pos[1]))
        down_z = float(pos[2]) + self.motion.grasp_dz
        plan = self._plan(xy, down_z, yaws, seed, ignore=cube)
        if isinstance(plan, Plan) or shift != (0.0, 0.0):
            return plan
        if plan.reason.startswith(UNREACH):
            return self._reach_pick(xy, down_z, yaws, seed, cube) or plan
        return self._clear_pick(xy, down_z, yaws, seed, cube) or plan

    def _reach_pick(
        self,
        xy: tuple[float, float],
        down_z: float,
        yaws: list[float],
        seed: np.ndarray,
        cube: int,
    ) -> Plan | None:
        """A grasp of a cube just past the hand's reach, off its centre toward the base by
        one of ``reach_shifts``, with the fingers closing across that direction (so the pads
        stay on the faces and closing moves nothing); ``None`` if none is feasible."""
        dx, dy = xy[0] - self.base_xy[0], xy[1] - self.base_xy[1]
        r = math.hypot(dx, dy)
        if r == 0.0:
            return None
        ux, uy = dx / r, dy / r
        # fingers close along (-sin yaw, cos yaw): the yaw most nearly across the radius
        yaw = min(yaws, key=lambda w: abs(-math.sin(w) * ux + math.cos(w) * uy))
        for d in self.check.reach_shifts:
            plan = self._plan((xy[0] - d * ux, xy[1] - d * uy), down_z, [yaw], seed, cube)
            if isinstance(plan, Plan):
                return plan
        return None

    def _clear_pick(
        self,
        xy: tuple[float, float],
        down_z: float,
        yaws: list[float],
        seed: np.ndarray,
        cube: int,
    ) -> Plan | None:
        """A grasp of a cube whose centred grasp would touch a neighbour, the hand moved
        along its closing axis (either way, by one of ``clear_shifts``) away from it: the
        outer face of one finger clears the neighbour, the other still clears the cube;
        ``None`` if none is feasible."""
        for d in self.check.clear_shifts:
            for yaw in yaws:
                ax, ay = -math.sin(yaw), math.cos(yaw)  # the closing axis
                for sign in (1.0, -1.0):
                    aim = (xy[0] + sign * d * ax, xy[1] + sign * d * ay)
                    plan = self._plan(aim, down_z, [yaw], seed, cube)
                    if isinstance(plan, Plan):
                        return plan
        return None

    def plan_place(
        self,
        scene: Scene,
        cube: int,
        cell: tuple[float, float],
        hand_xyz: np.ndarray,
        hand_yaw: float,
        seed: np.ndarray,
        height: float = 0.0,
    ) -> Plan | Infeasible:
        """Set the held ``cube`` down on ``cell``, square to the grid: the hand turns so the
        cube's faces align with the cells, and aims so the cube's centre (not the hand's)
        lands on the cell's centre. ``height`` lifts the release point (a release too high)."""
        self.sync(scene)
        g = self.cfg.grid
        if not (0 <= cell[0] < g and 0 <= cell[1] < g):
            return Infeasible(f"unreachable: cell {cell} is not on the grid")
        xy = scene.cell_xy(cell)
        hits = self.free_cell(xy, ignore=cube)
        if hits:
            return Infeasible(f"collision: the cell is taken by {hits[0]}")
        pos, orn = scene.cube_pose(cube)
        turn = -grid_yaw(orn, self.pb)  # hand rotation that squares the cube to the grid
        d = np.asarray(pos[:2]) - np.asarray(hand_xyz[:2])  # cube centre from the hand, world
        down_z = self.cfg.cube / 2 + self.motion.release_gap + (hand_xyz[2] - pos[2]) + height
        for alt in (0.0, math.pi / 2, -math.pi / 2):
            r = turn + alt
            c, s = math.cos(r), math.sin(r)
            aim = (xy[0] - (c * d[0] - s * d[1]), xy[1] - (s * d[0] + c * d[1]))
            yaw = (hand_yaw + r + math.pi) % (2 * math.pi) - math.pi
            plan = self._plan(aim, down_z, [yaw], seed, ignore=cube)
            if isinstance(plan, Plan):
                return plan
        return plan

    def pick_feasible(self, scene: Scene, cube: int) -> Infeasible | None:
        plan = self.plan_pick(scene, cube, np.asarray(HOME))
        return plan if isinstance(plan, Infeasible) else None


def pose_joints(pb: Any, cid: int, robot: int, q: Any, fingers: float) -> None:
    """Set a Panda's seven arm joints to ``q`` and both fingers to ``fingers``, at rest (one
    ``resetJointStatesMultiDof`` call: as ``resetJointState`` joint by joint, velocities 0)."""
    values = [[float(v)] for v in q] + [[float(fingers)]] * len(FINGERS)
    pb.resetJointStatesMultiDof(robot, [*ARM, *FINGERS], values, physicsClientId=cid)


def _closing_tilt(axes: np.ndarray, yaw: float) -> float:
    """How far from horizontal (|z|) the cube axis lies that the fingers would close along
    at hand ``yaw`` (``axes``: the cube's three axes, one a row)."""
    closing = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    k = int(np.argmax(np.abs(axes @ closing)))
    return float(abs(axes[k, 2]))


_PLANNERS: dict[tuple, MotionPlanner] = {}


def motion_planner(
    cfg: SceneConfig,
    n_cubes: int,
    motion: MotionConfig,
    check: CheckConfig = CheckConfig(),
    arm: int = 0,
) -> MotionPlanner:
    """The process's mirror for a scene and motion configuration (planning for arm ``arm``)."""
    key = (cfg, n_cubes, motion, check, arm)
    if key not in _PLANNERS:
        _PLANNERS[key] = MotionPlanner(cfg, n_cubes, motion, check, arm)
    return _PLANNERS[key]
