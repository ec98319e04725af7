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
    "panda-pushed": (PANDA_ID, {"q": 0.05}),  # a push through the simulator, 5 % per step
    "panda-camera": (PANDA_ID, {"perception": "camera"}),  # cells from depth + segmentation
    "panda-camera-pushed": (PANDA_ID, {"perception": "camera", "q": 0.05}),
    "panda-random": (PANDA_ID, {"randomize": True}),  # per-episode domain randomization
    "panda-camera-random": (PANDA_ID, {"perception": "camera", "randomize": True}),
}
"""World name -> its registered id and the kwargs of the variant (``PandaSwap``'s
``feedback=True``: the motion planner re-chooses the buffer; ``q``, ``perception`` and
``randomize`` as on the rearrangement's Panda worlds of the same names). ``neuroplanner panda
table --worlds`` takes every name; ``rollout --world`` routes the names it shares with the
rearrangement's Panda worlds to those."""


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
