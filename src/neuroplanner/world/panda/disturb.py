"""What the Panda envs (swap and rearrangement) share beyond the executive: the per-episode
random streams (disturbances, perception noise, domain randomization, each its own so that
turning one on leaves the others' draws as they were) and the disturbance itself, a real push
through the simulator."""

from __future__ import annotations

from typing import Any

import numpy as np

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.executive import PandaExecutive, Randomization
from neuroplanner.world.panda.perception import Status
from neuroplanner.world.panda.primitives import Arm

PUSH_SPEED = (0.6, 1.3)  # m/s, a disturbance's shove (a cube slides about 2-9 cm on the table)
PUSH_SETTLE_S = 0.6  # simulated seconds after a shove, for the table to come to rest


def episode_streams(env: PandaExecutive, seed: int | None, rand: Randomization | None) -> None:
    """Seed ``env``'s per-episode streams from the episode's ``seed`` (``[seed, k]``; without
    a seed, from its ``np_random``): ``disturb_rng`` (k 1), ``percept_rng`` (k 2) and, with
    ``rand``, this episode's friction, mass, cube edge, camera pose and light (k 3)."""

    def stream(k: int) -> np.random.Generator:
        return np.random.default_rng(
            [int(seed), k] if seed is not None else env.np_random.integers(2**63)
        )

    env.disturb_rng = stream(1)  # type: ignore[attr-defined]
    env.percept_rng = stream(2)
    env.draw_dynamics(None if rand is None else stream(3), rand or Randomization())


def disturb(env: PandaExecutive, q: float, info: dict[str, Any]) -> bool:
    """With probability ``q`` (drawn from ``env.disturb_rng``), someone else pushes a table
    cube: a horizontal shove (:data:`PUSH_SPEED` m/s, a random direction) through the
    simulator, which then runs until the table comes to rest; perception reads the result, and
    the tidy reflex acts on it as after a primitive. ``info["disturbed"]`` is the cube (or
    stays ``None``); ``env.lost`` is updated. Returns whether a cube was pushed."""
    rng: np.random.Generator = env.disturb_rng  # type: ignore[attr-defined]
    if q <= 0 or rng.random() >= q:
        return False
    table = [r.cube for r in env.truth if r.status is not Status.HELD]
    if not table:
        return False
    env._restore()
    cube = int(rng.choice(table))
    ang, speed = rng.uniform(0.0, 2 * np.pi), rng.uniform(*PUSH_SPEED)
    s = env.scene
    s.pb.resetBaseVelocity(
        s.cubes[cube],
        (speed * np.cos(ang), speed * np.sin(ang), 0.0),
        (0, 0, 0),
        physicsClientId=s.cid,
    )
    arm = Arm(s, env.motion)
    arm.finger_target = env.grip
    arm.hold()
    env.phase = f"disturbance: someone pushes cube {cube_name(cube)}"
    s.step(round(PUSH_SETTLE_S / env.cfg.timestep))
    env.phase = ""
    env._perceive()
    info["disturbed"] = cube
    if env.tidy:
        info["tidied"] = [*(info.get("tidied") or []), *env._tidy(arm)]
        env.grip = arm.finger_target
    env.lost = any(r.status is Status.OFF_TABLE for r in env.truth)
    return True
