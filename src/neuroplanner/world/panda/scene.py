"""The Panda tabletop in PyBullet: a table, a G x G grid of cells, cubes, fixed obstacles.

The arm's base stands on the table at the origin, looking along +x; the grid is centred in
front of it where a top-down grasp reaches every cell (the far corner cells are about 0.76 m
from the base, inside the Panda's 0.855 m reach). Cell ``(i, j)`` lies at world
``x = cx + (i - (G-1)/2) * cell``, ``y = cy + (j - (G-1)/2) * cell``, so the abstract world's
coordinates map one-to-one onto cells on the table.

One physics client serves every environment of a process (a client with a Panda costs about
90 MB, so hundreds of envs stepped in lockstep could not each have one). The physics state is
the world: an env alone on its client (a rearrangement run, a demo, episodes one after
another) never has it rebuilt, so whatever happens in the simulation between or during
primitives (a push, a cube still sliding) is what the next primitive meets. Only when another
env has used the client since is an env's last state (a :class:`Snapshot`: poses, velocities,
joint states) put back, from a contact-free blank state; every episode starts from that blank
state too, so an episode does not depend on what ran before it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.world.panda import require_pybullet

PANDA_URDF = "franka_panda/panda.urdf"
ARM = tuple(range(7))  # the seven revolute joints
FINGERS = (9, 10)  # prismatic, 0 (closed) .. 0.04 m each
EE_LINK = 11  # panda_grasptarget: between the finger pads
HOME = (0.0, -0.25, 0.0, -2.0, 0.0, 1.8, math.pi / 4)
ARM_FORCE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # the Panda's joint torque limits, N m
PARK = (5.0, 5.0, -1.0)  # where unused bodies wait, far below and away (0.5 m apart)


PALETTE = (
    (220, 60, 50),
    (50, 110, 220),
    (40, 170, 80),
    (240, 180, 30),
    (160, 70, 200),
    (30, 190, 200),
    (240, 120, 180),
    (140, 90, 40),
    (120, 200, 40),
    (250, 130, 40),
    (90, 90, 160),
    (200, 200, 200),
)


def colour_of(i: int) -> tuple[int, int, int]:
    """Cube ``i``'s colour, the same in the simulation and on the frames."""
    return PALETTE[i % len(PALETTE)]


def park(k: int) -> tuple[float, float, float]:
    return (PARK[0] + 0.5 * k, PARK[1], PARK[2])


@dataclass(frozen=True)
class Snapshot:
    """A scene's dynamic state between primitives (see :meth:`Scene.save`)."""

    joints: tuple[tuple[float, float], ...]
    bodies: tuple[tuple[tuple[float, ...], ...], ...]
    obstacle_cells: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class SceneConfig:
    """Geometry and physics of the scene; every length in metres."""

    grid: int = 10  # cells per side, as the abstract world's G
    cell: float = 0.05  # cell pitch
    center: tuple[float, float] = (0.52, 0.0)  # where the grid's centre lies on the table
    cube: float = 0.03  # cube edge
    cube_mass: float = 0.05
    obstacle: float = 0.04  # obstacle footprint edge
    obstacle_height: float = 0.04
    max_obstacles: int = 6  # obstacle bodies made up front (unused ones are parked)
    table: tuple[float, float] = (1.1, 1.0)  # table top extent (x, y), its near edge at x -0.2
    rim: float = 0.008  # height of the tray rim around the grid (0: no rim)
    rim_gap: float = 0.5  # cells between the grid's edge and the rim's inner face
    timestep: float = 1.0 / 240.0  # the simulator's rate
    arm_collisions: bool = True  # the arm links (not only hand, fingers) in contact detection
    solver_iterations: int = 20
    substeps: int = 2  # solver substeps per simulator step
    contact_erp: float = 0.5  # share of a contact's penetration the solver removes per step
    friction: float = 1.0
    # one Panda per entry, its base at (x, y) on the table turned by yaw (rad) about z; the
    # first is ``Scene.robot`` (two Pandas facing each other: ``world/twopandas``)
    bases: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    table_x0: float = -0.2  # the table's near edge (x)
    home: tuple[float, ...] = HOME  # every arm's joint angles when an episode starts

    @property
    def table_x(self) -> tuple[float, float]:
        return (self.table_x0, self.table_x0 + self.table[0])

    @property
    def table_y(self) -> tuple[float, float]:
        return (-self.table[1] / 2, self.table[1] / 2)


class Scene:
    """The bodies of one physics client, and the cell <-> world geometry."""

    def __init__(self, cfg: SceneConfig = SceneConfig(), n_cubes: int = 2) -> None:
        require_pybullet()
        import pybullet as pb
        import pybullet_data

        self.cfg, self.n_cubes, self.pb = cfg, n_cubes, pb
        self.cid = pb.connect(pb.DIRECT)
        c = self.cid
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(cfg.timestep, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            numSolverIterations=cfg.solver_iterations,
            numSubSteps=cfg.substeps,
            contactERP=cfg.contact_erp,
            deterministicOverlappingPairs=1,
            warmStartingFactor=0.0,
            physicsClientId=c,
        )
        self.table = self._box(
            (cfg.table[0] / 2, cfg.table[1] / 2, 0.025),
            (cfg.table_x[0] + cfg.table[0] / 2, 0.0, -0.025),
            0.0,
            (0.75, 0.65, 0.5, 1),
        )
        self.rims = self._rims()
        self.robots = [
            pb.loadURDF(
                PANDA_URDF,
                (bx, by, 0),
                pb.getQuaternionFromEuler((0, 0, byaw)),
                useFixedBase=True,
                flags=pb.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
                physicsClientId=c,
            )
            for bx, by, byaw in cfg.bases
        ]
        self.robot = self.robots[0]
        for robot in self.robots:
            for j in (*ARM, *FINGERS):
                pb.changeDynamics(robot, j, linearDamping=0, angularDamping=0, physicsClientId=c)
            for j in FINGERS:
                pb.changeDynamics(robot, j, lateralFriction=cfg.friction, physicsClientId=c)
            if not cfg.arm_collisions:
                # the base and the seven arm links stay high above the cubes and obstacles
                # (the motion planner checks the whole arm on its mirror); bench_panda.py
                # times the difference (small: the step's cost is the solver, not contacts)
                for link in range(-1, 8):
                    pb.setCollisionFilterGroupMask(robot, link, 0, 0, physicsClientId=c)
        self.gears: list[int] = []
        self._gear()
        h = cfg.cube / 2
        self.cubes = [
            self._box((h, h, h), park(i), cfg.cube_mass, (*np.divide(colour_of(i), 255), 1))
            for i in range(n_cubes)
        ]
        ho = cfg.obstacle / 2
        self.obstacles = [
            self._box(
                (ho, ho, cfg.obstacle_height / 2), park(n_cubes + k), 0.0, (0.35, 0.35, 0.35, 1)
            )
            for k in range(cfg.max_obstacles)
        ]
        self.obstacle_cells: tuple[tuple[int, int], ...] = ()
        self.steps = 0  # simulator steps taken, for the speed benchmark
        # the env whose world the client's physics state is now (see ``PandaExecutive``)
        self.owner: object | None = None
        # with ``probe`` on, every step measures how deep any cube sinks into the table, the
        # rim, an obstacle or another cube (``deepest``: metres, and where; see ``penetration``)
        self.probe = False
        self.deepest: tuple[float, str] = (0.0, "")
        self.recorder: Callable[[Scene], None] | None = None  # e.g. a GIF's frame grabber
        self.record_every = 24
        # a state with no contacts and no solver history: every layout starts from it, so an
        # episode does not inherit warm-start data from whichever episode used the client last
        self.blank = int(pb.saveState(physicsClientId=c))

    def _gear(self) -> None:
        """The two fingers move as one (the real hand's mechanism), so a grasp centres the
        cube. Made afresh on every restore: a constraint's solver state is not part of a
        saved state, and would carry one episode's history into the next."""
        pb, c = self.pb, self.cid
        for gear in self.gears:
            pb.removeConstraint(gear, physicsClientId=c)
        self.gears = []
        for robot in self.robots:
            gear = pb.createConstraint(
                robot,
                FINGERS[0],
                robot,
                FINGERS[1],
                pb.JOINT_GEAR,
                (1, 0, 0),
                (0, 0, 0),
                (0, 0, 0),
                physicsClientId=c,
            )
            pb.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=c)
            self.gears.append(gear)

    def _rims(self) -> list[int]:
        grey = (0.55, 0.45, 0.35, 1)
        return [self._box(half, pos, 0.0, grey) for half, pos in rim_boxes(self.cfg)]

    def _box(
        self, half: Sequence[float], pos: Sequence[float], mass: float, rgba: Sequence[float]
    ) -> int:
        pb, c = self.pb, self.cid
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=c)
        body = pb.createMultiBody(mass, col, vis, pos, physicsClientId=c)
        pb.changeDynamics(body, -1, lateralFriction=self.cfg.friction, physicsClientId=c)
        return body

    # --- geometry --------------------------------------------------------------------------------
    def cell_xy(self, cell: Sequence[float]) -> tuple[float, float]:
        """World (x, y) of a cell's centre."""
        g, w = self.cfg.grid, self.cfg.cell
        cx, cy = self.cfg.center
        return (cx + (cell[0] - (g - 1) / 2) * w, cy + (cell[1] - (g - 1) / 2) * w)

    def nearest_cell(self, x: float, y: float) -> tuple[int, int]:
        """The cell whose centre is nearest (may lie outside the grid)."""
        g, w = self.cfg.grid, self.cfg.cell
        cx, cy = self.cfg.center
        return (round((x - cx) / w + (g - 1) / 2), round((y - cy) / w + (g - 1) / 2))

    def cell_coords(self, x: float, y: float) -> tuple[float, float]:
        """World (x, y) in fractional cell coordinates."""
        g, w = self.cfg.grid, self.cfg.cell
        cx, cy = self.cfg.center
        return ((x - cx) / w + (g - 1) / 2, (y - cy) / w + (g - 1) / 2)

    def on_table(self, x: float, y: float) -> bool:
        (x0, x1), (y0, y1) = self.cfg.table_x, self.cfg.table_y
        return x0 <= x <= x1 and y0 <= y <= y1

    # --- state ------------------------------------------------------------------------------
    def layout(
        self,
        cubes: Sequence[tuple[float, float]],
        obstacles: Sequence[tuple[int, int]] = (),
        yaws: Sequence[float] | None = None,
    ) -> None:
        """Cubes at rest on cells (or points), obstacles on cells, the arm at home, hand open."""
        pb, c, cfg = self.pb, self.cid, self.cfg
        self._clean()
        if len(obstacles) > cfg.max_obstacles:
            from neuroplanner.errors import NeuroplannerError

            raise NeuroplannerError(
                f"{len(obstacles)} obstacles, the scene holds at most {cfg.max_obstacles}"
            )
        for i, body in enumerate(self.cubes):
            x, y = self.cell_xy(cubes[i])
            yaw = 0.0 if yaws is None else yaws[i]
            orn = pb.getQuaternionFromEuler((0, 0, yaw))
            pb.resetBasePositionAndOrientation(body, (x, y, cfg.cube / 2), orn, physicsClientId=c)
            pb.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        for k, body in enumerate(self.obstacles):
            if k < len(obstacles):
                x, y = self.cell_xy(obstacles[k])
                pos: Sequence[float] = (x, y, cfg.obstacle_height / 2)
            else:
                pos = park(self.n_cubes + k)
            pb.resetBasePositionAndOrientation(body, pos, (0, 0, 0, 1), physicsClientId=c)
        self.obstacle_cells = tuple((int(a), int(b)) for a, b in obstacles)
        for robot in self.robots:
            for j, q in zip(ARM, cfg.home, strict=True):
                pb.resetJointState(robot, j, q, 0.0, physicsClientId=c)
            for j in FINGERS:
                pb.resetJointState(robot, j, 0.04, 0.0, physicsClientId=c)

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.pb.stepSimulation(physicsClientId=self.cid)
            self.steps += 1
            if self.probe:
                depth, where = self.penetration()
                if depth > self.deepest[0]:
                    self.deepest = (depth, f"{where} at step {self.steps}")
            if self.recorder is not None and self.steps % self.record_every == 0:
                self.recorder(self)

    def penetration(self) -> tuple[float, str]:
        """The deepest interpenetration (m, >= 0) of a cube with the table, the rim, an
        obstacle or another cube in the current contact set, and which pair it is."""
        pb, c = self.pb, self.cid
        names = {self.table: "the table", **{b: "the rim" for b in self.rims}}
        names.update({b: f"obstacle {k}" for k, b in enumerate(self.obstacles)})
        names.update({b: f"cube {k}" for k, b in enumerate(self.cubes)})
        deepest, where = 0.0, ""
        for k, body in enumerate(self.cubes):
            for pt in pb.getContactPoints(bodyA=body, physicsClientId=c):
                other = pt[2]
                if other in self.robots or other not in names or -pt[8] <= deepest:
                    continue
                deepest, where = -pt[8], f"cube {k} into {names[other]}"
        return deepest, where

    def save(self) -> Snapshot:
        """The bodies' poses and velocities and the arms' joint states, as plain data.

        Not ``saveState``: in pybullet 3.2.7 a state id handed out after a ``removeState``
        restores another state, and keeping every state costs 0.26 MB each.
        """
        pb, c = self.pb, self.cid
        joints = tuple(
            tuple(pb.getJointState(r, j, physicsClientId=c)[:2])
            for r in self.robots
            for j in (*ARM, *FINGERS)
        )
        bodies = tuple(
            (
                *pb.getBasePositionAndOrientation(b, physicsClientId=c),
                *pb.getBaseVelocity(b, physicsClientId=c),
            )
            for b in (*self.cubes, *self.obstacles)
        )
        return Snapshot(joints, bodies, self.obstacle_cells)

    def _clean(self) -> None:
        """Back to the blank state with no contact history: one step with every body parked
        apart drops the broadphase pairs, and with them the contact manifolds whose cached
        impulses (``restoreState`` keeps them) would warm-start the next episode's contacts."""
        pb, c = self.pb, self.cid
        pb.restoreState(stateId=self.blank, physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)
        pb.restoreState(stateId=self.blank, physicsClientId=c)
        self._gear()

    def restore(self, snap: Snapshot) -> None:
        """Back to ``snap``, from the contact-free blank state, so that nothing (contact
        caches, solver warm starts) carries over from whatever ran in this client before:
        an episode's physics depends only on its own history."""
        pb, c = self.pb, self.cid
        self._clean()
        rj = [(r, j) for r in self.robots for j in (*ARM, *FINGERS)]
        for (r, j), (q, v) in zip(rj, snap.joints, strict=True):
            pb.resetJointState(r, j, q, v, physicsClientId=c)
        for b, (pos, orn, lin, ang) in zip(
            (*self.cubes, *self.obstacles), snap.bodies, strict=True
        ):
            pb.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=c)
            pb.resetBaseVelocity(b, lin, ang, physicsClientId=c)
        self.obstacle_cells = snap.obstacle_cells

    def cube_pose(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and quaternion (4,) of cube ``i``."""
        pos, orn = self.pb.getBasePositionAndOrientation(self.cubes[i], physicsClientId=self.cid)
        return np.asarray(pos), np.asarray(orn)

    def arm_q(self, robot: int | None = None) -> np.ndarray:
        """The arm's joint angles (``robot``: a body id of ``robots``, default the first)."""
        r = self.robot if robot is None else robot
        states = self.pb.getJointStates(r, ARM, physicsClientId=self.cid)
        return np.array([s[0] for s in states])

    def finger_q(self, robot: int | None = None) -> float:
        r = self.robot if robot is None else robot
        return float(self.pb.getJointState(r, FINGERS[0], physicsClientId=self.cid)[0])

    def close(self) -> None:
        if self.pb.isConnected(self.cid):
            self.pb.disconnect(self.cid)


def rim_boxes(
    cfg: SceneConfig,
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(half extents, centre) of the four walls of a low tray rim whose inner faces lie
    ``rim_gap`` cells outside the grid. A cube dropped in transport flies on with the hand's
    speed; the rim keeps it where the arm can still reach it (a cube against the rim is off
    the grid, and perception says so), except in the tray's two far corners: a cube there can
    rest up to 0.822 m from the base, past the hand's top-down reach (0.803 m, see
    ``examples/panda_reach.py``; the far corner cells are 0.778 m away); a grasp nearer the
    base (``CheckConfig.reach_shifts``) takes back the first 8 mm of that
    (docs/panda-rearrange.md)."""
    if cfg.rim <= 0:
        return []
    half = (cfg.grid / 2 + cfg.rim_gap) * cfg.cell  # grid centre to the rim's inner face
    t, h = 0.005, cfg.rim / 2  # half thickness, half height
    cx, cy = cfg.center
    return [((t, half + 2 * t, h), (cx + sx * (half + t), cy, h)) for sx in (-1, 1)] + [
        ((half + 2 * t, t, h), (cx, cy + sy * (half + t), h)) for sy in (-1, 1)
    ]


_SHARED: dict[tuple[SceneConfig, int], Scene] = {}


def shared_scene(cfg: SceneConfig = SceneConfig(), n_cubes: int = 2) -> Scene:
    """The process's one scene per configuration (environments share it via saved states)."""
    key = (cfg, n_cubes)
    if key not in _SHARED or not _SHARED[key].pb.isConnected(_SHARED[key].cid):
        _SHARED[key] = Scene(cfg, n_cubes)
    return _SHARED[key]
