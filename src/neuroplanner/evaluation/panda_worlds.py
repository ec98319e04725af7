"""The swap worlds a rollout can run in, by name: the abstract grid and the simulated Panda's
variants (need pybullet), each a registered Gymnasium id and the kwargs of its variant (as
Gymnasium registers ``LunarLanderContinuous``). The swap's closed loop (``closed_loop``) and
the Panda tables (``panda``) build their conditions from here."""

from __future__ import annotations

from typing import Any

from neuroplanner.errors import NeuroplannerError

GRID_ID = "neuroplanner/CubeSwap-v0"
PANDA_ID = "neuroplanner/PandaSwap-v0"

SWAP_ENVS: dict[str, tuple[str, dict[str, Any]]] = {
    "grid": (GRID_ID, {}),  # the abstract world (CubeSwap)
    "panda": (PANDA_ID, {}),
    "panda-notidy": (PANDA_ID, {"tidy": False}),
    "panda-obstacles": (PANDA_ID, {"obstacles": 2, "obstacle_on_temp": True, "feedback": True}),
    "panda-obstacles-nofeedback": (PANDA_ID, {"obstacles": 2, "obstacle_on_temp": True}),
}
"""World name -> its registered id and the kwargs of the variant (``PandaSwap``'s
``feedback=True``: the motion planner re-chooses the buffer)."""


def swap_env(name: str) -> tuple[str, dict[str, Any]]:
    """The registered id and kwargs of swap world ``name``; a Panda world checks that pybullet
    is there (one line saying how to install it)."""
    if name not in SWAP_ENVS:
        raise NeuroplannerError(f"unknown world {name!r}: use one of {', '.join(SWAP_ENVS)}")
    env_id, kwargs = SWAP_ENVS[name]
    if env_id == PANDA_ID:
        from neuroplanner.world.panda import require_pybullet

        require_pybullet()
    return env_id, dict(kwargs)
