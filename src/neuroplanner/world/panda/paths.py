"""Collision checks along a primitive's whole joint-space path, and a sampling-based motion
planner (RRT-Connect, OMPL's) where the straight path would collide.

The fast path is the one the arm always took: the straight joint-space line between IK
waypoints (``feasibility.py`` checks the waypoints and the hand at its lowest pose). Here that
line is checked at every ``resolution`` radians of joint motion against the other cubes, the
obstacles and the rim, with the held cube carried along in the hand (its pose relative to the
hand fixed as perceived when the check starts). Only where the line collides is a path
planned: OMPL's RRT-Connect in the 7-D joint space within the joint limits, the same validity
check at every state and along every edge, then shortened greedily (a vertex is dropped when
the straight line past it is free), all on the never-stepped mirror. Without OMPL
(``pip install ompl``) or when no path is found in ``time_limit`` seconds the command is
infeasible, and the reason (what the arm would touch) is the motion planner's feedback.

Determinism: OMPL samples from one process-wide random generator, seeded once here; RRT-Connect
runs only when a straight path collides, so an episode where it ran is reproduced by a fresh
process running the same episodes in the same order, not independently of earlier ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from neuroplanner.world.domain import cube_name

if TYPE_CHECKING:
    from neuroplanner.world.panda.feasibility import MotionPlanner

_SEEDED = False


@dataclass(frozen=True)
class PathConfig:
    resolution: float = 0.03  # rad: the largest joint step between checked configurations
    time_limit: float = 1.0  # s of RRT-Connect per query
    margin: float = 0.001  # m: closer than this to a body counts as a collision on the way
    rrt: bool = True  # plan around a colliding straight path (else: infeasible)


@dataclass(frozen=True)
class Carried:
    """The held cube: its body in the mirror and its pose in the hand's frame."""

    cube: int
    pos: tuple[float, float, float]
    orn: tuple[float, float, float, float]


class PathChecker:
    """Whole-path checks and RRT-Connect on a :class:`MotionPlanner`'s mirror."""

    def __init__(self, mp: MotionPlanner, cfg: PathConfig = PathConfig()) -> None:
        self.mp, self.cfg, self.pb = mp, cfg, mp.pb
        self.rrt_calls = 0  # queries that needed RRT-Connect
        self.rrt_found = 0

    def carried(self, scene: Any, cube: int, hand_pos: Any, hand_orn: Any) -> Carried:
        """The held ``cube``'s pose relative to the hand, from the simulation."""
        pb = self.pb
        pos, orn = scene.cube_pose(cube)
        inv = pb.invertTransform(hand_pos, hand_orn)
        rel = pb.multiplyTransforms(inv[0], inv[1], tuple(pos), tuple(orn))
        return Carried(cube, tuple(rel[0]), tuple(rel[1]))

    def hits(self, q: np.ndarray, fingers: float, ignore: set[int], held: Carried | None) -> str:
        """What the arm (and the cube it carries) would touch at ``q`` ('' if nothing)."""
        mp, pb, c, m = self.mp, self.pb, self.mp.cid, self.cfg.margin
        mp._set(q, fingers)
        skip = set(ignore) | ({held.cube} if held else set())
        named = [(f"cube {cube_name(i)}", b) for i, b in enumerate(mp.cubes) if i not in skip]
        named += [(f"obstacle {k}", b) for k, b in mp.live_obstacles]
        named += [("the rim", b) for b in mp.rims]
        named += [("the other arm", b) for b in mp.others]
        for n, b in named:
            if pb.getClosestPoints(mp.robot, b, m, physicsClientId=c):
                return n
        if held is not None:
            from neuroplanner.world.panda.scene import EE_LINK

            st = pb.getLinkState(
                mp.robot, EE_LINK, computeForwardKinematics=True, physicsClientId=c
            )
            pos, orn = pb.multiplyTransforms(st[4], st[5], held.pos, held.orn)
            body = mp.cubes[held.cube]
            pb.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=c)
            for n, b in named:
                if pb.getClosestPoints(body, b, m, physicsClientId=c):
                    return f"{n} (with the cube in the hand)"
        return ""

    def segment(
        self, q0: np.ndarray, q1: np.ndarray, fingers: float, ignore: set[int], held: Carried | None
    ) -> str:
        """The first body the straight joint-space line from ``q0`` to ``q1`` touches."""
        k = max(1, int(np.ceil(float(np.abs(q1 - q0).max()) / self.cfg.resolution)))
        for i in range(1, k + 1):
            hit = self.hits(q0 + (q1 - q0) * (i / k), fingers, ignore, held)
            if hit:
                return hit
        return ""

    def path(
        self,
        q0: np.ndarray,
        q1: np.ndarray,
        fingers: float,
        ignore: set[int],
        held: Carried | None,
        restore: Any = None,
    ) -> list[np.ndarray] | str:
        """Joint waypoints from ``q0`` to ``q1`` (``[q1]`` when the straight line is free,
        else an RRT-Connect path), or the reason there is none. ``restore`` (a callable)
        puts the mirror's bodies back where they were (a carried cube moves in the checks)."""
        try:
            hit = self.segment(q0, q1, fingers, ignore, held)
            if not hit:
                return [q1]
            if not self.cfg.rrt:
                return f"collision: on the way the arm would touch {hit}"
            self.rrt_calls += 1
            found = self._rrt(q0, q1, fingers, ignore, held)
            if found is None:
                return f"collision: no free path found, the straight one would touch {hit}"
            self.rrt_found += 1
            return found
        finally:
            if restore is not None:
                restore()

    def _rrt(
        self, q0: np.ndarray, q1: np.ndarray, fingers: float, ignore: set[int], held: Carried | None
    ) -> list[np.ndarray] | None:
        try:
            from ompl import base as ob
            from ompl import geometric as og
            from ompl import util as ou
        except ImportError:  # an optional dependency: without it, a colliding path is refused
            return None
        global _SEEDED
        if not _SEEDED:
            ou.setLogLevel(ou.LOG_NONE)
            ou.RNG.setSeed(1)
            _SEEDED = True
        mp = self.mp
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for j in range(7):
            bounds.setLow(j, float(mp.lower[j]))
            bounds.setHigh(j, float(mp.upper[j]))
        space.setBounds(bounds)
        space.setLongestValidSegmentFraction(self.cfg.resolution / space.getMaximumExtent())
        ss = og.SimpleSetup(space)

        def valid(s: Any) -> bool:
            return not self.hits(np.array([s[j] for j in range(7)]), fingers, ignore, held)

        ss.setStateValidityChecker(valid)
        start, goal = space.allocState(), space.allocState()
        for j in range(7):
            start[j], goal[j] = float(q0[j]), float(q1[j])
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
        if not ss.solve(self.cfg.time_limit) or not ss.haveExactSolutionPath():
            return None
        p = ss.getSolutionPath()
        pts = [np.array([p.getState(i)[j] for j in range(7)]) for i in range(p.getStateCount())]
        return self._shorten(pts, fingers, ignore, held)

    def _shorten(
        self, pts: list[np.ndarray], fingers: float, ignore: set[int], held: Carried | None
    ) -> list[np.ndarray]:
        """Greedy, deterministic shortcuts: from each kept vertex, the farthest one the
        straight line reaches freely. Returns the waypoints after the start."""
        out, i = [], 0
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1 and self.segment(pts[i], pts[j], fingers, ignore, held):
                j -= 1
            out.append(pts[j])
            i = j
        return out
