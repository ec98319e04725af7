"""Does a two-Panda episode depend on the episodes the env ran before it? The learned policy,
pre-checked, N 8, p 0.2, one env for the seeds given, in turn; one line per episode (ticks and
simulator steps). Compare a seed alone with the same seed after others::

    python bench/two_pandas_history.py 1 54      # sleeping cubes, seed 54 alone
    python bench/two_pandas_history.py 1 56,54   # ... after seed 56
    python bench/two_pandas_history.py 0 56,54   # every cube awake (the default)
"""

from __future__ import annotations

import sys

from neuroplanner.online.loader import load_policy
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twopandas.env import TwoPandas
from neuroplanner.world.twopandas.precheck import PreChecked, checked_view


def main() -> None:
    sleeping, seeds = bool(int(sys.argv[1])), [int(x) for x in sys.argv[2].split(",")]
    env = TwoPandas(cubes=8, grid=10, split=0.6, p=0.2, feedback=False, sleeping=sleeping)
    pol = PreChecked(load_policy("two-arms", domain=env.domain))
    for k, seed in enumerate(seeds):
        s0 = env.scene.steps
        rec = run_episode(env, pol, seed, view=checked_view)
        steps = env.scene.steps - s0
        head = f"sleeping {sleeping} seed {seed} after {seeds[:k]}:"
        print(head, rec.success, rec.steps, steps)


if __name__ == "__main__":
    main()
