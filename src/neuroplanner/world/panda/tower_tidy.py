"""The tower world's tidy reflex: what the executive does below the planner after every
primitive, so that the state the planner sees is one it can act on.

Two kinds of cube are set down again, unperturbed, one at a time (at most
``TowerConfig.tidy_rounds`` per primitive):

* **unseated**: a clear cube tilted, not resting flat on the table or on a cube's top, more
  than ``seat_tol`` beside its support's centre, or alone on the table off every spot. An
  off-centre cube goes back on its support, centred (the planner's state does not change);
  the others go to a free spot (the planner sees them on the table). With the camera the
  off-centre check is left out: the camera sees only the sides of a cube under another, so
  its estimate of that cube leans toward the camera (``vision.on_relations``) and every
  tower would look off-centre.
* **in the way**: the top of a tower that the hand would touch grasping a clear cube (a cube
  dropped beside a tower: the hand is 0.2 m long). It goes to a free spot, the planner sees a
  tower one cube lower, and the cube beside it can be grasped.

A cube the reflex cannot grasp (and no tower top in the way explains it) is **pushed** to
where a top-down grasp reaches it (``tower_push.py``), then set on a spot in the next round; a
cube no push frees either stays as perception sees it (a tilted cube is on the table for the
planner), and the planner's command on it is refused, then the livelock rule ends the episode.
"""

from __future__ import annotations

import math
from typing import Any

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.feasibility import Infeasible
from neuroplanner.world.panda.perception import TILT_DEG, Status
from neuroplanner.world.panda.primitives import Arm, Plan, execute_pick
from neuroplanner.world.panda.tower_motion import check_path
from neuroplanner.world.panda.tower_push import execute_push, plan_push, rise_from
from neuroplanner.world.stacking.state import TABLE, Op, StackAction

# the env is a ``towers.PandaStack``, which calls these (named loosely: towers.py imports this
# module, and the layout test forbids import cycles, type-only ones too)
PandaStack = Any

NEAR = 0.13  # m: half the hand's length and half a cube, and a margin


def unseated(env: PandaStack) -> list[tuple[int, str]]:
    """Clear cubes to set down again, and why (see the module)."""
    s, half, tc = env.state, env.cfg.cube / 2, env.towers
    spots = env.spots.spots(env.scene)
    out = []
    for c in s.tops():
        r, b = env.reports[c], s.below[c]
        x, y, z = r.xyz
        if r.status is Status.OFF_TABLE:
            continue
        if r.tilt > TILT_DEG:
            out.append((c, "tilted"))
        elif b == TABLE and z > half + 0.008:
            out.append((c, "not resting flat"))
        elif b >= 0 and env.camera is None and _beside(env, c, b) > tc.seat_tol:
            out.append((c, f"off-centre on {cube_name(b)}"))
        elif b == TABLE and min(math.hypot(x - u, y - v) for u, v in spots) > tc.spot_tol:
            out.append((c, "off a spot"))
    return out


def _beside(env: PandaStack, a: int, b: int) -> float:
    pa, pb = env.reports[a].xyz, env.reports[b].xyz
    return math.hypot(pa[0] - pb[0], pa[1] - pb[1])


def blocker(env: PandaStack, why: str) -> int | None:
    """The top of the tower holding the cube a refusal's reason names ("... would touch cube
    C"), or ``None``."""
    names = {cube_name(i): i for i in range(env.n)}
    tail = why.rsplit("cube ", 1)
    if len(tail) < 2 or tail[1].split(" ")[0] not in names:
        return None
    x = names[tail[1].split(" ")[0]]
    if env.state.below[x] < TABLE:  # held
        return None
    while env.state.above[x] >= 0:
        x = env.state.above[x]
    return x


def in_the_way(env: PandaStack) -> tuple[int, str] | None:
    """A tower top that stops the hand from grasping a clear cube, and why; ``None`` if every
    clear cube can be grasped (or what stops it is no cube)."""
    for c in env.state.tops():
        if env.reports[c].status is Status.OFF_TABLE or not _crowded(env, c):
            continue
        plan = env._plan(StackAction(Op.PICKUP, c), Arm(env.scene, env.motion), None)
        if isinstance(plan, Infeasible) and "touch cube" in plan.reason:
            top = blocker(env, plan.reason)
            if top is not None and top != c:
                return top, f"in the way of grasping {cube_name(c)}"
    return None


def _crowded(env: PandaStack, c: int) -> bool:
    """Some other cube stands within ``NEAR`` of ``c`` with its top above ``c``'s centre: only
    then can the hand (0.2 m long, its bottom 35 mm above the grasp point) touch it."""
    p = env.scene.cube_pose(c)[0]
    for i in range(env.n):
        if i != c:
            q = env.scene.cube_pose(i)[0]
            if math.hypot(q[0] - p[0], q[1] - p[1]) < NEAR and q[2] + env.cfg.cube / 2 > p[2]:
                return True
    return False


def tidy(env: PandaStack, arm: Arm) -> list[tuple[int, str, str]]:
    """Set down again what the module says, one cube per round; returns (cube, why, where
    perception saw it after, or why it could not)."""
    done: list[tuple[int, str, str]] = []
    pushes: dict[int, int] = {}
    for _ in range(env.towers.tidy_rounds):
        if env.state.held is not None:
            break
        messy = unseated(env)
        pick = messy[0] if messy else in_the_way(env)
        if pick is None:
            break
        c, why = pick
        plan = _pick_plan(env, arm, c)
        if isinstance(plan, Infeasible):
            top = blocker(env, plan.reason) if "touch cube" in plan.reason else None
            if top is None or top == c:
                pushed = _push(env, arm, c, why, plan, pushes)
                if isinstance(pushed, str):
                    done.append((c, why, pushed))
                    continue
                done.append((c, why, f"not tidied: {plan}; {pushed}"))
                break
            c, why = top, f"in the way of grasping {cube_name(c)}"
            plan = _pick_plan(env, arm, c)
            if isinstance(plan, Infeasible):
                done.append((c, why, f"not tidied: {plan}"))
                break
        _set_down(env, arm, c, why, plan)
        done.append((c, why, env._where(c)))
    return done


def _push(
    env: PandaStack, arm: Arm, c: int, why: str, plan: Infeasible, pushes: dict[int, int]
) -> str | Infeasible:
    """The recovery for a cube the reflex cannot grasp: a push to where a grasp reaches it
    (``tower_push.py``), at most ``PushConfig.per_cube`` times a primitive. Returns where
    perception saw the cube after, or why no push was made. A push that touches another
    cube counts as a command sent infeasible."""
    cfg = env.push
    if pushes.get(c, 0) >= cfg.per_cube:
        return Infeasible(f"no push: pushed {cfg.per_cube} times already")
    push = plan_push(env, c, cfg)
    if isinstance(push, Infeasible):
        return push
    pushes[c] = pushes.get(c, 0) + 1
    words = push.words(env.planner.base_xy)
    env.phase = f"recovery: {words} ({why}; the grasp: {plan})"
    env.monitor.watch({c})
    short = execute_push(arm, push, cfg, rise_from(env, push, cfg))
    env.monitor.watch(None)
    touched = env.monitor.what()
    env.sent_infeasible += bool(touched)
    env._perceive()
    env.phase = ""
    env.grip = arm.finger_target
    env.pushes += 1
    how = f" (stopped short: {short})" if short else ""
    where = f"pushed {words.split(' ', 2)[2]}{how}, then {env._where(c)}"
    return where + (f" ({touched})" * bool(touched))


def _pick_plan(env: PandaStack, arm: Arm, c: int) -> Plan | Infeasible:
    plan = env._plan(StackAction(Op.PICKUP, c), arm, None)
    if isinstance(plan, Plan):
        plan = check_path(env.scene, env.planner, env.paths, plan, c, None, env.motion.open_width)
    return plan


def _set_down(env: PandaStack, arm: Arm, c: int, why: str, plan: Plan) -> None:
    """Grasp ``c`` by ``plan``; if it is then in the hand, set it on its support (centred) if it
    was only off-centre there, else (or if that is infeasible) on a free spot."""
    name = cube_name(c)
    support = env.state.below[c]
    env.phase = f"tidy reflex: picking {name} up ({why})"
    execute_pick(arm, plan)
    env._perceive()
    if env.state.held == c:
        env.phase = f"tidy reflex: setting {name} down again"
        dests = [support, TABLE] if why.startswith("off-centre") and support >= 0 else [TABLE]
        for d in dests:
            act = StackAction(Op.STACK if d >= 0 else Op.PUTDOWN, c, d)
            put = env._plan(act, arm, None)
            if isinstance(put, Plan):
                put = check_path(
                    env.scene, env.planner, env.paths, put, c, c, env.motion.open_width
                )
            if isinstance(put, Plan):
                env._run(StackAction(Op.PUTDOWN, c), arm, put, None)
                break
        env._perceive()
    env.phase = ""
    env.grip = arm.finger_target
    env.tidied += 1


__all__ = ["TILT_DEG", "blocker", "in_the_way", "tidy", "unseated"]
