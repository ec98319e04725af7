"""How often the old cost potential ``max(0, 1 - c / (2 N + 2))`` was clipped at a world's start.

For ``--episodes`` starts of ``Rearrange-v0`` (G 10, seeds 0..) per N: the distribution of the
optimal cost ``c`` (primitives to go), the share of starts with a cycle, and the share with
``c >= 2 N + 2`` (potential 0 under the old normaliser: the first primitives earned nothing).
The normaliser is ``3 N`` now, which bounds ``c``.

Run:  python bench/rl_costs.py --episodes 2000
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import gymnasium as gym

from neuroplanner.world.rearrange import optimal_cost, structure
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cubes", type=int, nargs="+", default=[2, 3, 4])
    ap.add_argument("--episodes", type=int, default=2000)
    a = ap.parse_args()
    for n in a.cubes:
        env = gym.make(REARRANGE, cubes=n)
        costs: Counter[int] = Counter()
        cycles = 0
        for seed in range(a.episodes):
            env.reset(seed=seed)
            u = env.unwrapped
            costs[optimal_cost(u.domain, u.task, u.state)] += 1
            cycles += bool(structure(u.domain, u.task, u.state).cycles)
        clipped = sum(k for c, k in costs.items() if c >= 2 * n + 2)
        row = {"n": n, "starts": a.episodes, "cost": dict(sorted(costs.items()))}
        row |= {"with_cycle": cycles, "clipped_2n_plus_2": clipped, "max_cost_3n": 3 * n}
        print(json.dumps(row))


if __name__ == "__main__":
    main()
