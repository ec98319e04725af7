"""Two Pandas hand cubes over through the shared band: the two-arm expert on a 4-cube task
where two cubes start on one arm's side and end on the other's, written as a GIF.

Run: python examples/two_pandas_gif.py docs/two-pandas.gif
"""

from __future__ import annotations

import sys

from neuroplanner.world.domain import Task
from neuroplanner.world.twoarms import TwoArmExpert
from neuroplanner.world.twopandas.env import TwoPandas
from neuroplanner.world.twopandas.movie import episode_gif

# A (column 1) and D (column 8) must cross the table; B and C stay on their own side
TASK = Task(
    start=((1.0, 2.0), (2.0, 7.0), (7.0, 3.0), (8.0, 7.0)),
    goal=((8.0, 2.0), (0.0, 5.0), (9.0, 5.0), (1.0, 7.0)),
    temp=(5.0, 9.0),
)

env = TwoPandas(cubes=4, p=0.0, feedback=False)
out = episode_gif(env, TwoArmExpert(env.domain), 0, sys.argv[1], fps=4.0, task=TASK)
print(out)
