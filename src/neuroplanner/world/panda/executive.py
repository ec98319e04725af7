"""``PandaExecutive``: the layer below the task planner shared by the Panda envs (swap and
rearrangement): a primitive executed as arm motions with its whole path checked, judged on the
true poses, shown to the planner through perception (true poses or the camera), the tidy
reflex, the client's physics state kept as the env's world, feasibility queries, and the
per-episode domain randomization.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import (
    Attempt,
    AttemptTracker,
    Pos,
    Primitive,
    State,
    cube_name,
)
from neuroplanner.world.panda.cell_push import push_free
from neuroplanner.world.panda.feasibility import Infeasible, motion_planner
from neuroplanner.world.panda.paths import Carried, PathChecker
from neuroplanner.world.panda.perception import (
    CubeReport,
    Status,
    held_by_hand,
    perceive,
    settled_on,
    to_state,
)
from neuroplanner.world.panda.primitives import (
    Arm,
    MotionConfig,
    Perturbation,
    Plan,
    execute_pick,
    execute_place,
)
from neuroplanner.world.panda.scene import (
    EE_LINK,
    FINGERS,
    Scene,
    SceneConfig,
    Snapshot,
    shared_scene,
)
from neuroplanner.world.panda.tower_push import PushConfig
from neuroplanner.world.panda.vision import Camera, CameraConfig


@dataclass(frozen=True)
class PerturbConfig:
    """What a perturbed primitive does (one kind drawn uniformly per perturbed attempt)."""

    pick_kinds: tuple[str, ...] = ("offset",)
    place_kinds: tuple[str, ...] = ("drop", "high")
    offset: tuple[float, float] = (0.01, 0.03)  # m, grasp offset magnitude (random direction)
    drop_at: tuple[float, float] = (0.15, 0.95)  # fraction of the transport move
    release_height: tuple[float, float] = (0.04, 0.14)  # m above a normal release


@dataclass(frozen=True)
class Randomization:
    """Ranges of the per-episode domain randomization (uniform draws; ``randomize=True``)."""

    friction: tuple[float, float] = (0.6, 1.2)  # cubes, fingers and table (default 1.0)
    cube_mass: tuple[float, float] = (0.03, 0.08)  # kg (default 0.05)
    camera_eye: float = 0.03  # m, each axis of the perception camera's position
    camera_target: float = 0.02  # m, each axis of the point it looks at
    # m, the cube edge, one of these (default 0.03): each edge is its own scene and mirror
    # (a pybullet collision shape cannot be resized), so the draw is from a few values
    cube_edge: tuple[float, ...] = (0.027, 0.0285, 0.03, 0.0315, 0.033)
    light_elevation: tuple[float, float] = (30.0, 80.0)  # degrees; azimuth uniform
    light_colour: tuple[float, float] = (0.7, 1.0)  # each RGB channel of the camera's light


FULL_OPEN = 0.04  # m per finger, the Panda hand's limit
TIDY = {Status.TILTED, Status.STACKED, Status.BETWEEN, Status.OFF_GRID}


class PandaExecutive:
    """The layer below the task planner, shared by the Panda envs (swap and rearrangement):
    execute a primitive as arm motions, judge it by perception, tidy what perception finds
    not flat on a cell, save and restore the scene, answer feasibility queries.

    A host env draws whether a primitive is perturbed (its failure model) and provides
    ``domain``, ``task``, ``state``, ``tracker``, ``t``, ``np_random``, ``scene``, ``planner``,
    ``cfg``, ``motion``, ``perturb``, ``tidy``, ``tidy_rounds``, ``grip``, ``reports``,
    ``obstacles``, ``primitive_failures``, ``infeasible_commands``, ``lost`` and ``_snap`` (see
    :class:`PandaSwap`)."""

    domain: Any
    task: Any
    state: State
    tracker: AttemptTracker
    t: int
    np_random: np.random.Generator
    scene: Scene
    planner: Any
    paths: PathChecker
    cfg: SceneConfig
    base_cfg: SceneConfig
    motion: MotionConfig
    perturb: PerturbConfig
    tidy: bool
    tidy_rounds: int
    push_cfg: PushConfig | None
    recoveries: int
    push_touched: int
    grip: float
    reports: list[CubeReport]
    truth: list[CubeReport]
    camera: Camera | None
    camera_base: CameraConfig
    dynamics: tuple[float, float]
    percept_rng: np.random.Generator
    percepts: int
    percept_wrong: int
    phase: str
    obstacles: tuple[tuple[int, int], ...]
    primitive_failures: int
    infeasible_commands: int
    lost: bool
    _snap: Snapshot | None
    restores: int
    _placed: tuple[float, float] | None
    log: list[dict[str, Any]]
    render_mode: str | None

    def _configure(
        self,
        grid: int,
        cubes: int,
        scene: SceneConfig | None,
        motion: MotionConfig | None,
        perturb: PerturbConfig | None,
        obstacles: int,
        tidy: bool,
        tidy_rounds: int,
        perception: str = "truth",
        camera: CameraConfig | None = None,
        push: bool | PushConfig = True,
    ) -> None:
        """Check and keep the scene, motion, perturbation and tidy settings of a host env
        (``obstacles``: how many the task asks for, a fixed one included; ``push``: the tidy
        reflex's push for a cube it cannot grasp, ``False`` for none), and build the scene
        and its motion planner for ``cubes`` cubes."""
        cfg = scene or SceneConfig(grid=grid)
        if cfg.grid != grid:
            raise NeuroplannerError(f"scene grid {cfg.grid} differs from env grid {grid}")
        if obstacles > cfg.max_obstacles:
            raise NeuroplannerError(f"at most {cfg.max_obstacles} obstacles fit this scene")
        self.cfg, self.motion = cfg, motion or MotionConfig()
        self.base_cfg = cfg  # the configured scene (randomization may change the cube edge)
        self.perturb = perturb or PerturbConfig()
        self.tidy, self.tidy_rounds = tidy, tidy_rounds
        self.push_cfg = PushConfig() if push is True else push or None
        self.scene = shared_scene(cfg, cubes)
        self.planner = motion_planner(cfg, cubes, self.motion)
        self.paths = PathChecker(self.planner)
        if perception not in ("truth", "camera"):
            raise NeuroplannerError(f"unknown perception {perception!r}: use truth or camera")
        self.camera_base = camera or CameraConfig()
        self.camera = Camera(self.camera_base) if perception == "camera" else None
        self.percept_rng = np.random.default_rng(0)
        self._snap = None

    def _lay_out(self, start: Any) -> None:
        """Start an episode's scene (the task and obstacles already drawn): the cubes at
        ``start``, the obstacles, the arm holding above the table with the hand open, the
        per-episode counters at zero; the state is what perception then sees, as after every
        primitive, and the scene is saved for the feasibility queries."""
        self.infeasible_commands = 0
        self.recoveries = 0  # the tidy reflex's pushes of a cube it could not grasp
        self.push_touched = 0  # of them, pushes whose arm touched another cube
        self.lost = False
        self.phase = ""  # what the executive is doing beyond the commanded primitive
        self.log = []  # per executed or refused primitive, for statistics
        self.grip = self.motion.open_width
        s = self.scene
        s.layout(start, self.obstacles)
        s.owner = self
        self._apply_dynamics()
        self.restores = 0  # times another env's use of the client made this one restore
        Arm(s, self.motion).hold()
        s.step(5)
        if self.camera is not None:
            self.camera.reset()
        self.percepts, self.percept_wrong = 0, 0
        self._perceive_now()
        self._save()

    def _log_entry(self, act: Any, info: dict[str, Any]) -> dict[str, Any]:
        """One primitive for the statistics: its perturbation, outcome, refusal, and for a
        place where the cube came to rest (in cells) and how far from the target."""
        e = {k: info.get(k) for k in ("perturbation", "outcome", "infeasible", "failed", "tidied")}
        e["primitive"] = act.kind.name
        e["landing"], e["landing_dist"], e["landing_off_grid"] = None, None, None
        if act.kind is Primitive.PLACE and self._placed is not None:
            (x, y), (tx, ty), g = self._placed, act.target, self.domain.grid
            e["landing"] = (round(x, 3), round(y, 3))
            e["landing_dist"] = float(np.hypot(x - tx, y - ty))
            e["landing_off_grid"] = not (-0.5 <= x < g - 0.5 and -0.5 <= y < g - 0.5)
        return e

    def solved(self) -> bool:
        """Every cube rests flat on its goal cell and the hand is empty."""
        assert self.task is not None
        return all(settled_on(r, g) for r, g in zip(self.truth, self.task.goal, strict=True))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from neuroplanner.world.panda.camera import snapshot

        self._restore()
        return snapshot(self.scene)

    def close(self) -> None:
        self._snap = None

    def _execute(self, act: Any, info: dict[str, Any], att: Attempt, perturbed: bool) -> None:
        """Execute attempt ``att`` of ``act`` (the host env's tracker numbered it), perturbed
        if the host's failure model said so (``perturbed``): the motions, their judgement, the
        tidy reflex; what happened goes into ``info``."""
        self._placed = None
        pert = self._draw(act.kind) if perturbed else None
        info["perturbation"] = pert.kind if pert else None
        before = self.state
        self._restore()
        arm = Arm(self.scene, self.motion)
        arm.finger_target = self.grip
        arm.hold()
        plan = self._plan(act, arm, pert)
        if isinstance(plan, Plan):
            plan = self._path(plan, act.cube if act.kind is Primitive.PICK else before.held, arm)
        if isinstance(plan, Infeasible):
            info["infeasible"] = str(plan)
            self.infeasible_commands += 1
            self.tracker.record(att, True)
            return
        if act.kind is Primitive.PICK:
            execute_pick(arm, plan)
        else:
            drop = pert.drop_at if pert is not None and pert.kind == "drop" else None
            execute_place(arm, plan, drop_at=drop)
            held = before.held
            if held is not None and held_by_hand(self.scene, held):
                # a cube wedged askew between the pads stays in the hand when they part
                # by the usual width: open fully (here, above the cell), once
                self.phase = "recovery: opening the hand fully (the cube stuck)"
                arm.grip(FULL_OPEN, self.motion.grip_s)
                self.phase = ""
                self.scene.step(round(self.motion.settle_s / self.cfg.timestep))
        self.grip = arm.finger_target
        self._perceive()
        self._placed = None
        if act.kind is Primitive.PLACE and before.held is not None:
            x, y, _ = self.truth[before.held].xyz
            self._placed = self.scene.cell_coords(x, y)
        fail, outcome = self._judge(act, before)
        self.tracker.record(att, fail)
        self.primitive_failures += fail
        info["failed"], info["outcome"] = fail, outcome
        info["tidied"] = self._tidy(arm) if self.tidy else []
        self.lost = any(r.status is Status.OFF_TABLE for r in self.truth)

    def _path(self, plan: Plan, cube: int | None, arm: Arm) -> Plan | Infeasible:
        return checked_path(self.paths, self.scene, plan, cube, self.state.held, arm)

    def _tidy(self, arm: Arm) -> list[tuple[int, str, str]]:
        """The executive's reflex below the task planner: a cube that perception finds not
        flat on one cell (tilted, stacked, between cells, off the grid) is picked up and set
        on the nearest free cell by the same motions, unperturbed, at most ``tidy_rounds``
        times, so the planner's observation (cells only) stays true; a cube no top-down grasp
        reaches is pushed to where one does first (``cell_push.py``, unless ``push=False``).
        Returns what it did: (cube, status before, status after, or what the push did)."""
        done: list[tuple[int, str, str]] = []
        pushed: dict[int, int] = {}
        for _ in range(self.tidy_rounds):
            messy = [r for r in self.reports if r.status in TIDY]
            if not messy or self.state.held is not None:
                break
            r = messy[0]
            plan = self.planner.plan_pick(self.scene, r.cube, self.scene.arm_q())
            if isinstance(plan, Infeasible):
                # a cube no top-down grasp reaches: pushed to where one does (``cell_push``),
                # then grasped in the next round
                got = (
                    push_free(self, arm, r.cube, str(r.status), plan, pushed)
                    if self.push_cfg is not None
                    else None
                )
                if isinstance(got, str):
                    done.append((r.cube, str(r.status), got))
                    continue
                tail = f"; {got}" if got is not None else ""
                done.append((r.cube, str(r.status), f"not tidied: {plan}{tail}"))
                break
            name = cube_name(r.cube)
            self.phase = f"tidy reflex: picking {name} up ({r.status})"
            execute_pick(arm, plan)
            self._perceive()
            if self.state.held == r.cube:
                self.phase = f"tidy reflex: setting {name} on the nearest free cell"
                self._tidy_place(arm, r)
            self.phase = ""
            self.grip = arm.finger_target
            done.append((r.cube, str(r.status), str(self.reports[r.cube].status)))
        return done

    def _tidy_place(self, arm: Arm, r: CubeReport) -> None:
        """Set the held cube on the free, feasible cell nearest to where it lay."""
        g = self.domain.grid
        x, y = r.xyz[0], r.xyz[1]
        cells = sorted(
            ((i, j) for i in range(g) for j in range(g)),
            key=lambda c: (np.hypot(*np.subtract(self.scene.cell_xy(c), (x, y))), c),
        )
        for c in cells[:12]:
            cell = (float(c[0]), float(c[1]))
            if not self.domain.is_free(self.state, cell) or c in self.obstacles:
                continue
            plan = self.planner.plan_place(
                self.scene, r.cube, cell, arm.ee(), arm.hand_yaw(), self.scene.arm_q()
            )
            if isinstance(plan, Plan):
                execute_place(arm, plan)
                break
        self._perceive()

    def _perceive(self) -> None:
        self._perceive_now()
        self._save()

    def _perceive_now(self) -> None:
        """The true poses (``truth``: the referee's, for success, lost cubes, the statistics)
        and what the planner is shown (``reports``, ``state``): the same, or with
        ``perception="camera"`` the camera's estimate (``vision.py``), counting the cubes it
        gets wrong (another cell, held or not, on a cell or not)."""
        self.truth = perceive(self.scene)
        if self.camera is None:
            self.reports = self.truth
        else:
            self.reports = self.camera.perceive(self.scene, self.percept_rng)
            for a, b in zip(self.reports, self.truth, strict=True):
                self.percepts += 1
                self.percept_wrong += _percept_key(a) != _percept_key(b)
        self.state = to_state(self.reports)

    def _plan(self, act: Any, arm: Arm, pert: Perturbation | None) -> Plan | Infeasible:
        return plan_primitive(self.planner, self.scene, act, self.state.held, arm, pert)

    def _judge(self, act: Any, before: State) -> tuple[bool, str]:
        """Did the primitive do what was asked? And what did perception see after it?"""
        if act.kind is Primitive.PICK:
            r = self.truth[act.cube]
            if r.status is Status.HELD:
                return False, "held"
            p = before.positions[act.cube]
            same = p is not None and r.cell == (int(p[0]), int(p[1]))
            return True, "missed" if same and r.status is Status.ON_CELL else f"moved, {r.status}"
        assert before.held is not None
        r = self.truth[before.held]
        assert act.target is not None
        if settled_on(r, act.target):
            return False, "on target" if r.status is Status.ON_CELL else "on target, off-centre"
        if r.status is Status.HELD:
            return True, "still held"
        where = "other cell" if r.status is Status.ON_CELL else str(r.status)
        return True, f"dropped, {where}"

    def _draw(self, kind: Primitive) -> Perturbation:
        return draw_perturbation(self.np_random, self.perturb, kind)

    def _save(self) -> None:
        self._snap = self.scene.save()

    def _restore(self) -> None:
        """Make this env's world the client's physics state. Nothing to do while this env
        owns the client (the physics state *is* its world, never rebuilt between
        primitives); only if another env used the client since is the state this env left
        put back from its snapshot (taken as the other env took the client over)."""
        if self._snap is None:
            raise NeuroplannerError(f"{type(self).__name__}: call reset() before step()")
        if self.scene.owner is not self:
            prev = self.scene.owner
            if isinstance(prev, PandaExecutive) and prev.scene is self.scene:
                prev._save()  # the other env's world as it is now, pushes and all
            self.scene.restore(self._snap)
            self.scene.owner = self
            self._apply_dynamics()
            self.restores += 1

    def draw_dynamics(self, rng: np.random.Generator | None, rand: Randomization) -> None:
        """This episode's friction and cube mass (the scene's defaults with ``rng`` None),
        and with a camera its pose, jittered; applied now and whenever this env takes the
        client back (another env's episode may have other values)."""
        cfg = self.base_cfg
        if rng is None:
            self.dynamics = (cfg.friction, cfg.cube_mass)
            if self.camera is not None:
                self.camera.cam = self.camera_base
            self._use_edge(cfg.cube)
            return
        self.dynamics = (float(rng.uniform(*rand.friction)), float(rng.uniform(*rand.cube_mass)))
        cam = self.camera_base
        if self.camera is not None:
            c = self.camera_base
            eye = tuple(float(v) for v in np.add(c.eye, rng.uniform(-1, 1, 3) * rand.camera_eye))
            tgt = np.add(c.target, rng.uniform(-1, 1, 3) * rand.camera_target)
            cam = replace(c, eye=eye, target=tuple(float(v) for v in tgt))  # type: ignore[arg-type]
        # drawn after the others, so that the draws above stay what they were before them
        edges = rand.cube_edge or (cfg.cube,)
        self._use_edge(float(edges[int(rng.integers(len(edges)))]))
        az, el = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(*rand.light_elevation))
        light = (np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el))
        colour = rng.uniform(*rand.light_colour, 3)
        if self.camera is not None:
            self.camera.cam = replace(
                cam,
                light_direction=tuple(float(v) for v in light),  # type: ignore[arg-type]
                light_colour=tuple(float(v) for v in colour),  # type: ignore[arg-type]
            )

    def _use_edge(self, edge: float) -> None:
        """This episode's cube edge: the scene and motion-planner mirror of the env's scene
        configuration with that edge (the process keeps one of each per configuration)."""
        if edge == self.cfg.cube:
            return
        self.cfg = replace(self.base_cfg, cube=edge)
        n = self.scene.n_cubes
        self.scene = shared_scene(self.cfg, n)
        self.planner = motion_planner(self.cfg, n, self.motion)
        self.paths = PathChecker(self.planner)

    def _apply_dynamics(self) -> None:
        pb, s = self.scene.pb, self.scene
        friction, mass = getattr(self, "dynamics", (self.cfg.friction, self.cfg.cube_mass))
        for b in s.cubes:
            pb.changeDynamics(b, -1, mass=mass, lateralFriction=friction, physicsClientId=s.cid)
        pb.changeDynamics(s.table, -1, lateralFriction=friction, physicsClientId=s.cid)
        for j in FINGERS:
            pb.changeDynamics(s.robot, j, lateralFriction=friction, physicsClientId=s.cid)

    def place_feasible(self, cell: Pos) -> Infeasible | None:
        """Whether a cube could be set down on ``cell`` now (the motion planner's check for a
        cube held as a fresh grasp would hold it): ``None`` if so, else the reason."""
        self._restore()
        s, mp = self.scene, self.planner
        g = self.domain.grid
        if not (0 <= cell[0] < g and 0 <= cell[1] < g):
            return Infeasible(f"unreachable: cell {cell} is not on the grid")
        hits = _cell_hits(self, cell)
        if hits:
            return Infeasible(f"collision: the cell is taken by {hits[0]}")
        x, y = s.cell_xy(cell)
        plan = mp._plan(
            (x, y),
            self.cfg.cube / 2 + self.motion.release_gap,
            [0.0, np.pi / 2],
            s.arm_q(),
            ignore=None,
        )
        return plan if isinstance(plan, Infeasible) else None

    def infeasible_cells(self) -> np.ndarray:
        """(G, G) bool: cells where no cube can be placed now (obstacle, cube, unreachable,
        or the hand would collide). Slow (a plan per cell): for feedback at reset."""
        g = self.domain.grid
        return np.array(
            [
                [self.place_feasible((float(i), float(j))) is not None for j in range(g)]
                for i in range(g)
            ]
        )


def _percept_key(r: CubeReport) -> tuple[tuple[int, int], bool, bool]:
    return (r.cell, r.status is Status.HELD, r.status in TIDY or r.status is Status.OFF_TABLE)


def _cell_hits(env: PandaExecutive, cell: Pos) -> list[str]:
    env.planner.sync(env.scene)
    return env.planner.free_cell(env.scene.cell_xy(cell), ignore=None)


def plan_primitive(
    mp: Any, s: Scene, act: Any, held: int | None, arm: Arm, pert: Perturbation | None
) -> Plan | Infeasible:
    """The waypoints of ``act`` (a Pick or a Place; ``held``: the cube in ``arm``'s hand) for
    ``arm`` on its motion planner ``mp``, perturbed as ``pert`` says where that is feasible."""
    q = arm.q()
    if act.kind is Primitive.PICK:
        shift = pert.offset if pert is not None and pert.kind == "offset" else (0.0, 0.0)
        plan = mp.plan_pick(s, act.cube, q)
        if isinstance(plan, Plan) and shift != (0.0, 0.0):
            # feasible as commanded; the perturbed motion aims beside the cube
            off = mp.plan_pick(s, act.cube, q, shift=shift)
            plan = off if isinstance(off, Plan) else plan
        return plan
    assert held is not None and act.target is not None
    plan = mp.plan_place(s, held, act.target, arm.ee(), arm.hand_yaw(), q)
    if isinstance(plan, Plan) and pert is not None and pert.kind == "high":
        high = mp.plan_place(
            s, held, act.target, arm.ee(), arm.hand_yaw(), q, height=pert.release_height
        )
        plan = high if isinstance(high, Plan) else plan
    return plan


def checked_path(
    pc: PathChecker, s: Scene, plan: Plan, cube: int | None, held: int | None, arm: Arm
) -> Plan | Infeasible:
    """Check the primitive's whole motion, not only its waypoints (``paths.py``): the
    transport to above the cell (with the held cube carried, if any), the descent and the
    way back up; a transport that would collide gets an RRT-Connect path (``via``)."""
    mp = pc.mp
    q = arm.q()
    carried = None
    if held is not None:
        st = s.pb.getLinkState(arm.robot, EE_LINK, physicsClientId=s.cid)
        carried = pc.carried(s, held, st[4], st[5])
    w = arm.motion.open_width
    mp.sync(s)
    restore = lambda: mp.sync(s)  # noqa: E731  (a carried cube moves in the mirror)
    way = pc.path(q, plan.above, w, set(), carried, restore)
    if isinstance(way, str):
        return Infeasible(way)
    legs: list[tuple[np.ndarray, np.ndarray, set[int], Carried | None]]
    if held is None:  # a pick: down open around the cube, up with it (ignored)
        assert cube is not None
        legs = [(plan.above, plan.down, {cube}, None), (plan.down, plan.above, {cube}, None)]
    else:  # a place: down with the cube carried, up with the hand open
        legs = [(plan.above, plan.down, set(), carried), (plan.down, plan.above, {held}, None)]
    for a, b, ignore, c in legs:
        hit = pc.segment(a, b, w, ignore, c)
        restore()
        if hit:
            return Infeasible(f"collision: on the way the arm would touch {hit}")
    return replace(plan, via=tuple(way)) if len(way) > 1 else plan


def draw_perturbation(rng: np.random.Generator, pc: PerturbConfig, kind: Primitive) -> Perturbation:
    """One perturbation of a ``kind`` primitive, its kind and size drawn from ``rng``."""
    kinds = pc.pick_kinds if kind is Primitive.PICK else pc.place_kinds
    k = kinds[int(rng.integers(len(kinds)))]
    if k == "offset":
        ang = rng.uniform(0, 2 * np.pi)
        mag = rng.uniform(*pc.offset)
        return Perturbation("offset", offset=(mag * np.cos(ang), mag * np.sin(ang)))
    if k == "drop":
        return Perturbation("drop", drop_at=float(rng.uniform(*pc.drop_at)))
    return Perturbation("high", release_height=float(rng.uniform(*pc.release_height)))
