"""The push: the executive's recovery for a cube that no top-down grasp reaches (the tower
world's tidy reflex, ``tower_tidy.py``, and the swap and rearrangement worlds', ``cell_push.py``).

An offset grasp can knock a tower over, and a cube of it can come to rest where the tidy
reflex cannot grasp it: tilted against the tray's near rim by the arm's base, or past that rim,
inside the reach where the hand cannot point straight down (seeds 40048 and 40093 of the
towers table). The push slides (or tips) such a cube to a point where a top-down grasp reaches
it, clear of the others; the tidy reflex then sets it on a spot as it does any cube off a spot.

A push is planned on the motion planner's never-stepped mirror from the simulator's poses:

1. **Where to.** Directions every ``360 / directions`` degrees, away from the arm's base
   first, each at the distances of ``PushConfig.distances`` (shortest first). The cube's path,
   swept flat in 1 cm steps, must be clear of the other cubes, the obstacles and the rim (what
   a tilted cube leans on at the start excepted, until the path leaves it), its end on the
   table, and a top-down grasp of a cube resting there feasible (IK, the hand at its lowest
   pose clear of the other cubes).
2. **How.** The closed hand, pointing down or tilted along the push (``pitches``), its lowest
   point ``tips`` above the table, set behind the cube along the push as near as its descent
   clears it. Inverse kinematics at every ``step`` of the straight Cartesian line (the hand's
   orientation fixed, no joint jumping more than ``max_joint_step`` between neighbours), and
   each joint-space segment between checked as every primitive's path is (``PathChecker``:
   the whole arm against the other cubes, the obstacles and the rim; the pushed cube may be
   touched on the line and on the way back only), the hand's lowest point above the table;
   the transport to above the start is the ordinary whole-path check (RRT-Connect where the
   straight joint-space line collides).

The first candidate that passes is the push. If none does, no push is made (the reason says
the last check that failed) and the cube stays as it is. Executed: the hand closes, moves
above the start, descends, follows the line at ``speed`` (stopping if the hand presses on
anything but the cube, or the cube on anything but the table and the hand, harder than
``jam_force``, or the cube on the table harder than ``table_force`` or into it deeper than
``sink``; then it rises off the cube from where it stopped), backs off, rises and opens
again. Physics decides where the cube comes to rest; perception reads it, and the judge reads
the true poses as ever.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.feasibility import Infeasible, MotionPlanner
from neuroplanner.world.panda.primitives import (
    Arm,
    Plan,
    Steps,
    drive,
    grid_yaw,
    pressing,
    transporting,
)
from neuroplanner.world.panda.scene import FINGERS, HOME, Scene
from neuroplanner.world.panda.tower_motion import transport_height

PandaStack = Any  # a ``towers.PandaStack`` (named loosely, as in ``tower_tidy.py``)

HAND = 8  # the hand's link; the fingers are ``FINGERS``


@dataclass(frozen=True)
class PushConfig:
    """The push's candidates and its motion (see the module)."""

    directions: int = 16
    # m the cube is to travel; past 10 cm for a cube between the tray's near rim and the arm's
    # base, which can leave only along the rim (swap seed 10160: 16 cm)
    distances: tuple[float, ...] = (0.04, 0.07, 0.1, 0.13, 0.16, 0.2)
    tips: tuple[float, ...] = (0.006, 0.014, 0.022)  # m: the hand's lowest point above the table
    pitches: tuple[float, ...] = (0.0, -0.35, 0.35, -0.7, 0.7)  # rad the hand tilts along u
    offsets: tuple[float, ...] = (0.02, 0.028, 0.036, 0.046)  # m: grasp target behind the cube
    step: float = 0.01  # m between IK waypoints on a line
    speed: float = 0.08  # m/s along the push
    back: float = 0.01  # m the hand backs off after the push, before it rises
    lift: float = 0.08  # m it rises
    jam_force: float = 2.0  # N: a push stops where the hand or the cube presses harder
    # N: ... or the cube on the table, summed (its weight is 0.3-0.8 N; a tilted hand sliding
    # a flat cube presses it with about 7 N; 15 N sinks it about 0.4 mm, 120 N 2 mm)
    table_force: float = 15.0
    sink: float = 0.001  # m: ... or the cube sinks this far into the table
    max_joint_step: float = 0.3  # rad between neighbouring waypoints (no wrist flip)
    candidates: int = 20  # ends tried for the hand's path, at most
    margin: float = 0.003  # m: the swept cube's clearance from other bodies
    per_cube: int = 2  # pushes of one cube per primitive


@dataclass(frozen=True)
class Push:
    """A checked push of ``cube`` by ``travel`` m along ``u``: the joint waypoints of each
    leg (``way``: the transport to above the start, its last one that pose)."""

    cube: int
    u: tuple[float, float]
    travel: float  # m the cube is to move
    way: tuple[np.ndarray, ...]
    down: tuple[np.ndarray, ...]
    line: tuple[np.ndarray, ...]
    away: tuple[np.ndarray, ...]
    start: tuple[float, float, float]  # the grasp target where the line starts
    orn: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)  # the hand's orientation along the line
    retrace: bool = False  # the way back is the line and descent reversed (at ``speed``)

    def words(self, base_xy: tuple[float, float]) -> str:
        """``push B 4 cm away from the arm`` (the direction against the arm's base)."""
        x, y, _ = self.start
        r = math.hypot(x - base_xy[0], y - base_xy[1]) or 1.0
        radial = (self.u[0] * (x - base_xy[0]) + self.u[1] * (y - base_xy[1])) / r
        if radial > 0.7:
            where = "away from the arm"
        elif radial < -0.7:
            where = "toward the arm"
        else:
            side = self.u[0] * -(y - base_xy[1]) + self.u[1] * (x - base_xy[0])
            where = "to the arm's left" if side > 0 else "to the arm's right"
        return f"push {cube_name(self.cube)} {round(100 * self.travel)} cm {where}"


def plan_push(env: PandaStack, cube: int, cfg: PushConfig) -> Push | Infeasible:
    """The first feasible push of ``cube`` (see the module), or why there is none."""
    s, mp = env.scene, env.planner
    mp.sync(s)
    why: Infeasible = Infeasible("no push: no end on the table a top-down grasp reaches")
    tried = 0
    try:
        for u, d in _ends(env, cube, cfg):
            if tried >= cfg.candidates:
                break
            tried += 1
            got = _hand_path(env, cube, u, d, cfg)
            if isinstance(got, Push):
                return got
            why = got
    finally:
        mp.sync(s)
    return why


def _ends(
    env: PandaStack, cube: int, cfg: PushConfig
) -> Iterator[tuple[tuple[float, float], float]]:
    """Directions and distances whose swept path is clear and whose end a grasp reaches,
    shortest first, then away from the base first (checked lazily, in that order)."""
    s, mp = env.scene, env.planner
    pos = s.cube_pose(cube)[0]
    bx, by = mp.base_xy
    r = math.hypot(pos[0] - bx, pos[1] - by) or 1.0
    dirs = []
    for k in range(cfg.directions):
        a = 2 * math.pi * k / cfg.directions
        u = (math.cos(a), math.sin(a))
        dirs.append((-(u[0] * (pos[0] - bx) + u[1] * (pos[1] - by)) / r, k, u))
    for d in cfg.distances:
        for _, _, u in sorted(dirs):
            if _swept_clear(env, cube, u, d, cfg) and _graspable(env, cube, u, d):
                yield u, d


def _probe_hits(mp: MotionPlanner, cube: int, xy: tuple[float, float], yaw: float, m: float) -> set:
    """Bodies a flat cube at ``xy`` (turned ``yaw``) would come within ``m`` of."""
    pb, c, h = mp.pb, mp.cid, mp.cfg.cube / 2
    named = [(f"cube {cube_name(i)}", b) for i, b in enumerate(mp.cubes) if i != cube]
    named += [(f"obstacle {k}", b) for k, b in enumerate(mp.obstacles)]
    named += [("the rim", b) for b in mp.rims]
    orn = pb.getQuaternionFromEuler((0.0, 0.0, yaw))
    return {
        n
        for n, b in named
        if pb.getClosestPoints(
            bodyA=-1,
            bodyB=b,
            distance=m,
            collisionShapeA=mp.probe,
            collisionShapePositionA=(xy[0], xy[1], h + 0.001),
            collisionShapeOrientationA=orn,
            physicsClientId=c,
        )
    }


def _swept_clear(
    env: PandaStack, cube: int, u: tuple[float, float], d: float, cfg: PushConfig
) -> bool:
    s, mp = env.scene, env.planner
    pos, orn = s.cube_pose(cube)
    yaw = grid_yaw(orn, mp.pb)
    ts = np.arange(0.0, d + 0.02 + 1e-9, 0.01)
    start = _probe_hits(mp, cube, (pos[0], pos[1]), yaw, cfg.margin)
    left = not start
    for t in ts[1:]:
        xy = (pos[0] + u[0] * t, pos[1] + u[1] * t)
        if not s.on_table(xy[0], xy[1]):
            return False
        hits = _probe_hits(mp, cube, xy, yaw, cfg.margin)
        if hits and (left or not hits <= start):
            return False
        left = left or not hits
    return left


def _graspable(env: PandaStack, cube: int, u: tuple[float, float], d: float) -> bool:
    """A top-down grasp of ``cube`` resting flat at the push's end is feasible (on the mirror,
    with the heights ``PandaStack._plan`` uses)."""
    s, mp = env.scene, env.planner
    pos, orn = s.cube_pose(cube)
    base = grid_yaw(orn, mp.pb)
    xy = (pos[0] + u[0] * d, pos[1] + u[1] * d)
    yaws = [w + mp.base_yaw for w in (base, base + (math.pi / 2 if base <= 0 else -math.pi / 2))]
    z = transport_height(s, env.motion, None)
    low = sorted({z - 0.025, z - 0.04, *env.motion.low_approach}, reverse=True)
    mp.motion = replace(env.motion, transport_z=z, low_approach=tuple(low))
    try:
        half = mp.cfg.cube / 2
        plan = mp._plan(xy, half + env.motion.grasp_dz, yaws, s.arm_q(), ignore=cube)
    finally:
        mp.motion = env.motion
    return isinstance(plan, Plan)


def _orientations(pb: Any, u: tuple[float, float], cfg: PushConfig) -> list[tuple[float, ...]]:
    """The hand's orientations for a push along ``u``: the closed fingers side by side across
    the push (pitched along it by each of ``pitches``, either way round), then one behind the
    other along it."""
    a = math.atan2(u[1], u[0])

    def wrap(w: float) -> float:
        return (w + math.pi) % (2 * math.pi) - math.pi

    out = [
        tuple(pb.getQuaternionFromEuler((math.pi, beta, wrap(a + turn))))
        for beta in cfg.pitches
        for turn in (0.0, math.pi)
    ]
    out += [
        tuple(pb.getQuaternionFromEuler((math.pi, 0.0, wrap(a + t))))
        for t in (math.pi / 2, -math.pi / 2)
    ]
    return out


def _ik(mp: MotionPlanner, p: np.ndarray, orn: tuple[float, ...], seed: np.ndarray) -> Any:
    """IK for the grasp target at ``p``, the hand at ``orn``: from ``seed``, then from home."""
    xyz = (float(p[0]), float(p[1]), float(p[2]))
    for start in (seed, np.asarray(HOME)):
        q = mp.ik_pose(xyz, orn, np.asarray(start, float))
        if q is not None:
            return q
    return None


def _lowest(mp: MotionPlanner, q: np.ndarray) -> float:
    """The lowest point (m) of the hand and fingers (closed) at ``q``, from their AABBs."""
    mp._set(q, 0.0)
    return min(
        mp.pb.getAABB(mp.robot, link, physicsClientId=mp.cid)[0][2] for link in (HAND, *FINGERS)
    )


def _line(
    mp: MotionPlanner,
    a: np.ndarray,
    b: np.ndarray,
    orn: tuple[float, ...],
    seed: np.ndarray,
    cfg: PushConfig,
) -> list[np.ndarray] | None:
    """IK waypoints every ``step`` along the straight line from ``a`` to ``b`` (the first
    at ``a`` excluded), each seeded with the last; ``None`` where one does not converge or a
    joint jumps."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / cfg.step))
    out, q = [], seed
    for k in range(1, n + 1):
        p = a + (b - a) * (k / n)
        nq = _ik(mp, p, orn, q)
        if nq is None or float(np.abs(nq - q).max()) > cfg.max_joint_step:
            return None
        out.append(nq)
        q = nq
    return out


def _clear(env: PandaStack, qs: list[np.ndarray], ignore: set[int], low: float) -> str:
    """What the straight joint-space segments through ``qs`` would touch ('' if nothing),
    the hand's lowest point kept above ``low``."""
    pc, mp = env.paths, env.planner
    for q0, q1 in zip(qs, qs[1:], strict=False):
        hit = pc.segment(q0, q1, 0.0, ignore, None)
        if hit:
            return hit
        if _lowest(mp, q1) < low:
            return "the table"
    return ""


def _hand_path(
    env: PandaStack, cube: int, u: tuple[float, float], d: float, cfg: PushConfig
) -> Push | Infeasible:
    """The hand's motion for pushing ``cube`` by ``d`` along ``u``: the first orientation,
    tip height and start offset whose every leg passes (see the module)."""
    s, mp, pb = env.scene, env.planner, env.planner.pb
    pos, orn = s.cube_pose(cube)
    rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    w = np.array([u[0], u[1], 0.0])
    extent = mp.cfg.cube / 2 * float(np.abs(rot.T @ w).sum())  # the cube's reach along u
    uu = np.array([u[0], u[1], 0.0])
    q_now = s.arm_q()
    top = transport_height(s, env.motion, None)
    why = "no push: inverse kinematics does not converge on the line"
    for o in _orientations(pb, u, cfg):
        probe = _ik(mp, np.array([pos[0], pos[1], top]), o, q_now)
        if probe is None:
            continue
        drop = top - _lowest(mp, probe)  # the grasp target above the hand's lowest point
        for tip in cfg.tips:
            for off in cfg.offsets:
                got = _try(env, cube, pos, uu, extent + off, tip + drop, top, o, d, cfg, q_now)
                if isinstance(got, Push):
                    return got
                why = got.reason
                if not why.startswith("touch:cube " + cube_name(cube)):
                    break  # only touching the pushed cube itself calls for a start farther back
    return Infeasible(why.replace("touch:", "no push: the hand would touch "))


def _try(
    env: PandaStack,
    cube: int,
    pos: np.ndarray,
    uu: np.ndarray,
    behind: float,
    z: float,
    top: float,
    o: tuple[float, ...],
    d: float,
    cfg: PushConfig,
    q_now: np.ndarray,
) -> Push | Infeasible:
    mp, pc = env.planner, env.paths
    start = np.array([pos[0], pos[1], z]) - uu * behind
    above_p = np.array([start[0], start[1], top])
    above = _ik(mp, above_p, o, q_now)
    if above is None:
        return Infeasible("no push: inverse kinematics does not converge above the start")
    down = _line(mp, above_p, start, o, above, cfg)
    if down is None:
        return Infeasible("no push: inverse kinematics does not converge on the descent")
    hit = _clear(env, [above, *down], set(), 0.0)
    if hit:
        return Infeasible("touch:" + hit)
    gap = _gap(mp, cube, down[-1])
    travel = gap + d
    end = start + uu * travel
    line = _line(mp, start, end, o, down[-1], cfg)
    if line is None:
        return Infeasible("no push: inverse kinematics does not converge on the line")
    hit = _clear(env, [down[-1], *line], {cube}, 0.0)
    if hit:
        return Infeasible(f"no push: on the line the hand would touch {hit}")
    back = end - uu * cfg.back
    away = _line(mp, end, back, o, line[-1], cfg)
    up = None if away is None else _line(mp, back, back + [0, 0, cfg.lift], o, away[-1], cfg)
    retrace = away is None or up is None
    if away is None or up is None:
        # near the arm's base the hand cannot rise there at this orientation: it goes back
        # the way it came (the checked line and descent, reversed) instead
        away, up = [*reversed(line[:-1]), down[-1]], [*reversed(down[:-1]), above]
    hit = _clear(env, [line[-1], *away, *up], {cube}, 0.0)
    if hit:
        return Infeasible(f"no push: on the way back the hand would touch {hit}")

    def restore() -> None:
        mp.sync(env.scene)

    way = pc.path(q_now, above, 0.0, set(), None, restore)
    if isinstance(way, str):
        return Infeasible(f"no push: {way}")
    return Push(
        cube,
        (float(uu[0]), float(uu[1])),
        round(d, 3),
        tuple(way),
        tuple(down),
        tuple(line),
        tuple([*away, *up]),
        (float(start[0]), float(start[1]), float(start[2])),
        tuple(o),
        retrace,
    )


def _gap(mp: MotionPlanner, cube: int, q: np.ndarray) -> float:
    """The distance (m) between the closed hand at ``q`` and ``cube`` on the mirror."""
    mp._set(q, 0.0)
    pts = mp.pb.getClosestPoints(mp.robot, mp.cubes[cube], 0.2, physicsClientId=mp.cid)
    return max(0.0, min((p[8] for p in pts), default=0.0))


def jammed(scene: Scene, cube: int, cfg: PushConfig) -> str:
    """Why the push must stop now ('' if it need not): the hand presses on anything but
    ``cube``, or ``cube`` on anything but the table and the hand, harder than ``jam_force``;
    or ``cube`` presses on the table harder than ``table_force`` (summed over its contact
    points: a hand pressing the cube down as well as along), or sinks into it deeper than
    ``sink`` (the penetration ``getContactPoints`` reports)."""
    pb, c = scene.pb, scene.cid
    for pt in pb.getContactPoints(bodyA=scene.robot, physicsClientId=c):
        if pt[2] != scene.cubes[cube] and pt[9] > cfg.jam_force:
            return "the hand pressed on something else"
    on_table, deepest = 0.0, 0.0
    for pt in pb.getContactPoints(bodyA=scene.cubes[cube], physicsClientId=c):
        if pt[2] == scene.table:
            on_table, deepest = on_table + pt[9], max(deepest, -pt[8])
        elif pt[2] != scene.robot and pt[9] > cfg.jam_force:
            return "the cube pressed on something else"
    if on_table > cfg.table_force:
        return f"the cube pressed on the table with {on_table:.1f} N"
    if deepest > cfg.sink:
        return f"the cube sank {1000 * deepest:.1f} mm into the table"
    return ""


def _nearest(qs: tuple[np.ndarray, ...], q: np.ndarray) -> int:
    return int(np.argmin([float(np.abs(w - q).max()) for w in qs]))


Rise = Callable[[np.ndarray, np.ndarray], list[np.ndarray] | None]


def rise_from(env: PandaStack, push: Push, cfg: PushConfig) -> Rise:
    """For a push stopped on its line: the hand's way off the cube from where it stopped
    (the grasp target at ``p``, the arm at ``q``): back ``back`` and up ``lift`` at the
    push's orientation, checked as the planned legs are (the pushed cube may be touched);
    ``None`` where IK or the check fails."""

    def rise(p: np.ndarray, q: np.ndarray) -> list[np.ndarray] | None:
        mp = env.planner
        mp.sync(env.scene)
        try:
            uu = np.array([push.u[0], push.u[1], 0.0])
            back = p - uu * cfg.back
            away = _line(mp, p, back, push.orn, q, cfg)
            up = (
                None
                if away is None
                else _line(mp, back, back + [0, 0, cfg.lift], push.orn, away[-1], cfg)
            )
            if away is None or up is None or _clear(env, [q, *away, *up], {push.cube}, 0.0):
                return None
            return [*away, *up]
        finally:
            mp.sync(env.scene)

    return rise


def pushing(arm: Arm, push: Push, cfg: PushConfig, rise: Rise | None = None) -> Steps:
    """Close the hand, move above the start, descend, push along the line (stopping where
    ``jammed``), back off, rise, open. A push stopped on the line rises off the cube from where
    it stopped (``rise``, see :func:`rise_from`), or where that is not given or fails goes back
    the way it came (the checked line and descent, reversed) to above its start; one stopped on
    the descent rises the way it came. Returns why it stopped ('' if it ran through)."""
    m, s = arm.motion, arm.scene
    yield from arm.gripping(0.0, m.grip_s)
    plan = Plan(push.way[-1], push.down[-1], push.start[:2], 0.0, push.start[2], push.way)
    yield from transporting(arm, plan)
    why = ""
    if (
        yield from arm.following(
            push.down, m.descend_s, lambda: pressing(s, None) > m.contact_limit
        )
    ):
        why = "the hand met something on the descent"
        up = [*reversed(push.down[: _nearest(push.down, arm.q())]), push.way[-1]]
    else:
        dist = cfg.step * len(push.line)
        stop = [""]

        def jam() -> bool:
            stop[0] = jammed(s, push.cube, cfg)
            return bool(stop[0])

        if (yield from arm.following(push.line, max(0.2, dist / cfg.speed), jam)):
            why = stop[0]
            off = None if rise is None else rise(arm.ee(), arm.q())
            if off is not None:
                up = off
            else:
                k = _nearest(push.line, arm.q())
                back = [*reversed(push.line[:k]), push.down[-1]]
                yield from arm.following(back, max(0.2, cfg.step * (k + 1) / cfg.speed))
                up = [*reversed(push.down[:-1]), push.way[-1]]
        else:
            up = list(push.away)
    slow = cfg.step * len(push.away) / cfg.speed if push.retrace and up == list(push.away) else 0
    yield from arm.following(up, max(m.lift_s, slow))
    yield from arm.gripping(m.open_width, m.grip_s / 2)
    yield max(1, round(m.settle_s / s.cfg.timestep))
    return why


def execute_push(arm: Arm, push: Push, cfg: PushConfig, rise: Rise | None = None) -> str:
    """Run ``push``; returns why it stopped short ('' if it ran through)."""
    return str(drive(arm.scene, pushing(arm, push, cfg, rise)))


__all__ = ["Push", "PushConfig", "execute_push", "jammed", "plan_push", "rise_from"]
