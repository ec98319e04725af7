"""The push in the swap and rearrangement worlds: the tidy reflex's recovery for a cube that
no top-down grasp reaches (a cube dropped in transport onto the strip between the tray's near
rim and the arm's base, or tilted against the rim; swap seed 10160).

The push itself is the tower world's (``tower_push.py``: planned on the motion planner's
mirror, every leg checked, guarded on contact and on the cube's force on the table); this
module runs it from :class:`~neuroplanner.world.panda.executive.PandaExecutive`'s tidy reflex.
After a push the reflex tries the grasp again in its next round and sets the cube on the
nearest free cell as it does any cube off its cell. The arm's contacts with any other cube
during a push are watched (``tower_motion.ContactMonitor``); a push that touches one counts in
``push_touched``.
"""

from __future__ import annotations

from typing import Any

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.feasibility import Infeasible
from neuroplanner.world.panda.primitives import Arm
from neuroplanner.world.panda.scene import Scene
from neuroplanner.world.panda.tower_motion import ContactMonitor
from neuroplanner.world.panda.tower_push import PushConfig, execute_push, plan_push, rise_from

# the env is a ``PandaExecutive`` (named loosely: executive.py imports this module)
PandaExecutive = Any


def push_free(
    env: PandaExecutive, arm: Arm, cube: int, why: str, grasp: Infeasible, done: dict[int, int]
) -> str | Infeasible:
    """Push ``cube`` (which the reflex tidies for ``why`` but cannot grasp: ``grasp``) to where
    a top-down grasp reaches it, at most ``PushConfig.per_cube`` times per primitive
    (``done`` counts them). Returns what the push did (for ``info["tidied"]``), or why no push
    was made (the cube is left as it is)."""
    cfg: PushConfig = env.push_cfg
    if done.get(cube, 0) >= cfg.per_cube:
        return Infeasible(f"no push: pushed {cfg.per_cube} times already")
    push = plan_push(env, cube, cfg)
    if isinstance(push, Infeasible):
        return push
    done[cube] = done.get(cube, 0) + 1
    words = push.words(env.planner.base_xy)
    env.phase = f"recovery: {words} ({why}; the grasp: {grasp})"
    s: Scene = env.scene
    monitor = ContactMonitor()
    monitor.watch({cube})
    old, every = s.recorder, s.record_every

    def record(scene: Scene) -> None:
        if scene.steps % 4 == 0:
            monitor(scene)
        if old is not None and scene.steps % every == 0:
            old(scene)

    s.recorder, s.record_every = record, 1
    try:
        short = execute_push(arm, push, cfg, rise_from(env, push, cfg))
    finally:
        s.recorder, s.record_every = old, every
    touched = monitor.what()
    env.push_touched += bool(touched)
    env.recoveries += 1
    env.phase = ""
    env.grip = arm.finger_target
    env._perceive()
    how = f" (stopped short: {short})" if short else ""
    seen = env.reports[cube].status
    return (
        f"pushed {cube_name(cube)} {words.split(' ', 2)[2]}{how}, then {seen}"
        + f" ({touched})" * bool(touched)
    )


__all__ = ["push_free"]
