"""What the Panda envs (swap and rearrangement) share beyond the executive: the per-episode
random streams (disturbances, perception noise, domain randomization, each its own so that
turning one on leaves the others' draws as they were), the disturbance itself, a real push
through the simulator, and the livelock rule (:class:`Progress`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from neuroplanner.world.domain import cube_name
from neuroplanner.world.panda.executive import PandaExecutive, Randomization
from neuroplanner.world.panda.perception import Status
from neuroplanner.world.panda.primitives import Arm

PUSH_SPEED = (0.6, 1.3)  # m/s, a disturbance's shove (a cube slides about 2-9 cm on the table)
PUSH_SETTLE_S = 0.6  # simulated seconds after a shove, for the table to come to rest
LIVELOCK = 6  # the same command from the same perceived state this often: no progress


class Progress:
    """The livelock rule: the same command sent ``limit`` times from the same perceived state,
    each time refused or executed unperturbed and unpushed, ends the episode and says so,
    rather than run out the step budget. A retry after a perturbed attempt (the failure
    model's doing) or a push is not a loop of the planner's and does not count."""

    def __init__(self, limit: int = LIVELOCK) -> None:
        self.limit = limit
        self.visits: dict[tuple[Any, str], int] = {}
        self._pending: tuple[tuple[Any, str], int] | None = None

    def stuck(self, state: Any, act: Any) -> str | None:
        """Before ``act`` runs from ``state``: the reason to end the episode, or ``None``."""
        key = (state, str(act))
        sent = self.visits.get(key, 0) + 1
        self._pending = (key, sent)
        return (
            f"no progress: {act} sent {sent} times from the same state"
            if sent >= self.limit
            else None
        )

    def sent(self, info: dict[str, Any]) -> None:
        """After the command ran (``info``: its step's): count it unless a perturbation or a
        push explains a retry."""
        assert self._pending is not None
        key, sent = self._pending
        if info["infeasible"] is not None or (
            info["perturbation"] is None and info["disturbed"] is None
        ):
            self.visits[key] = sent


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
