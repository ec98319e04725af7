"""Two Franka Pandas facing each other across one table (PyBullet, headless), driven by the
two-arm rearrangement's joint actions (issue 20): the physical world of ``world/twoarms``.

Optional: needs ``pybullet`` (``pip install 'neuroplanner[sim]'``); no torch here. See
``docs/two-pandas.md``.
"""

ENV_ID = "neuroplanner/TwoPandas-v0"

__all__ = ["ENV_ID"]
