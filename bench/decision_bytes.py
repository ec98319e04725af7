"""Bytes per decision record of a rearrangement run, the figures behind
``neuroplanner.limits.RANDOM_STATE_BYTES`` and ``STEP_BYTES``: the Python memory that
``initial_data`` holds per decision, measured with ``tracemalloc``.

    PYTHONPATH=src python bench/decision_bytes.py
"""

from __future__ import annotations

import tracemalloc

import numpy as np

from neuroplanner.training.rearrange import initial_data
from neuroplanner.training.rearrange_config import RearrangeConfig
from neuroplanner.world.rearrange import Domain


def main() -> None:
    for random_states, episodes in ((4000, 0), (0, 200)):
        cfg = RearrangeConfig(random_states=random_states, expert_episodes=episodes)
        tracemalloc.start()
        examples = initial_data(cfg, Domain(cfg.grid), np.random.default_rng(0))
        held, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        n = len(examples)
        print(
            f"random states {random_states}, expert episodes {episodes}: {n} decisions, "
            f"{held / n:.0f} bytes held and {peak / n:.0f} at peak per decision"
        )


if __name__ == "__main__":
    main()
