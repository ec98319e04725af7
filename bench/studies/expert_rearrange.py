"""The optimal expert's closed-loop success and steps over the target sizes (scalar loop).

A sanity reference for the evaluation harness: the expert must finish every episode within the
step budget 20 N + 100 at p = 0.45 and q = 0.05, on the grid and in the continuous domain.
Run: python bench/studies/expert_rearrange.py [--episodes 100]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from neuroplanner.online.loop import run_episode
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv

GRID = ((2, 10), (4, 10), (8, 10), (16, 10), (32, 16), (64, 16), (64, 32), (128, 32))
CONTINUOUS = ((2, 10), (8, 10), (16, 10))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100, help="episodes per size")
    ap.add_argument("--p", type=float, default=0.45, help="failure probability")
    ap.add_argument("--q", type=float, default=0.05, help="disturbance probability")
    ap.add_argument("--seed", type=int, default=1000, help="episode i is seeded seed + i")
    a = ap.parse_args()
    print(f"load {os.getloadavg()}")
    for continuous, sizes in ((False, GRID), (True, CONTINUOUS)):
        for n, g in sizes:
            env = RearrangeEnv(n, g, p=a.p, q=a.q, continuous=continuous)
            pol, t0 = ExpertPolicy(env.domain), time.time()
            eps = [run_episode(pol, env, a.seed + i) for i in range(a.episodes)]
            steps = np.array([e.steps for e in eps])
            row = {
                "continuous": continuous,
                "n_cubes": n,
                "grid": g,
                "success": sum(e.success for e in eps),
                "episodes": a.episodes,
                "mean_steps": round(float(steps.mean()), 1),
                "max_steps": int(steps.max()),
                "budget": env.max_steps,
                "wall_s": round(time.time() - t0, 1),
            }
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
