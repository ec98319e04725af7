"""The swap and rearrangement worlds on a simulated Franka Panda (PyBullet, headless): scene,
primitives executed as motions, perception back into cells, motion-planner feasibility, the
Gymnasium envs (``PandaSwap``, ``PandaRearrange``).

Optional: needs ``pybullet`` (``pip install 'neuroplanner[sim]'``); nothing here imports torch.
"""

from __future__ import annotations

import os
import sys

from neuroplanner.errors import NeuroplannerError

INSTALL_HINT = "the Panda world needs pybullet: pip install 'neuroplanner[sim]'"


def require_pybullet() -> None:
    """Raise a one-line :class:`NeuroplannerError` saying how to install pybullet if missing."""
    try:
        _import_quietly()
        import pybullet_data  # noqa: F401
    except ImportError:
        raise NeuroplannerError(INSTALL_HINT) from None


def _import_quietly() -> None:
    """Import pybullet with file descriptor 2 on /dev/null: its C code prints a build-time
    banner there, a second line beside the CLI's one-line errors (issue 22)."""
    if sys.modules.get("pybullet") is not None:  # imported already (None: blocked, as absent)
        return
    sys.stderr.flush()
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)
