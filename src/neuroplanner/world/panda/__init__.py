"""The swap and rearrangement worlds on a simulated Franka Panda (PyBullet, headless): scene,
primitives executed as motions, perception back into cells, motion-planner feasibility, the
Gymnasium envs (``PandaSwap``, ``PandaRearrange``).

Optional: needs ``pybullet`` (``pip install 'neuroplanner[sim]'``); nothing here imports torch.
"""

from __future__ import annotations

from neuroplanner.errors import NeuroplannerError

INSTALL_HINT = "the Panda world needs pybullet: pip install 'neuroplanner[sim]'"


def require_pybullet() -> None:
    """Raise a one-line :class:`NeuroplannerError` saying how to install pybullet if missing."""
    try:
        import pybullet  # noqa: F401
        import pybullet_data  # noqa: F401
    except ImportError:
        raise NeuroplannerError(INSTALL_HINT) from None
