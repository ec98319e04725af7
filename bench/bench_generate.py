"""Dataset generation speed: the vectorised generator against a plain per-step Python loop.

Both produce the same padded arrays for the same kind of episodes (discrete 10x10, p 0.2,
maxlen 30); the loop runs the scalar expert and domain one step at a time. Pinned to one core.
Run: python bench/bench_generate.py [--episodes N]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from neuroplanner.data.dataset import episodes_to_arrays
from neuroplanner.data.encoding import Encoding
from neuroplanner.data.simulate import simulate_swap
from neuroplanner.world.domain import Domain, FailureModel, random_swap_task
from neuroplanner.world.expert import run_expert


def vectorised(n: int, seed: int) -> tuple[int, float]:
    t = time.perf_counter()
    out = simulate_swap(Domain(10), n, 0.2, 30, np.random.default_rng(seed))
    return int(out["mask"].sum()), time.perf_counter() - t


def plain_loop(n: int, seed: int) -> tuple[int, float]:
    dom, rng = Domain(10), np.random.default_rng(seed)
    t = time.perf_counter()
    eps = [
        run_expert(dom, random_swap_task(dom, rng), FailureModel(0.2), rng, 30) for _ in range(n)
    ]
    out = episodes_to_arrays(eps, Encoding(dom), 30)
    return int(out["mask"].sum()), time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200_000, help="vectorised episodes per run")
    ap.add_argument("--loop-episodes", type=int, default=5_000, help="plain-loop episodes")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    vec = [vectorised(args.episodes, s) for s in range(args.repeats)]
    loop = [plain_loop(args.loop_episodes, s) for s in range(args.repeats)]
    v_rate = max(s / t for s, t in vec)
    l_rate = max(s / t for s, t in loop)
    res = {
        "vectorised_timesteps_per_s": round(v_rate),
        "plain_loop_timesteps_per_s": round(l_rate),
        "speedup": round(v_rate / l_rate, 1),
        "episodes": args.episodes,
        "cores": 1,
    }
    print(json.dumps(res, indent=2))
    print(
        f"vectorised {v_rate / 1e6:.2f} M timesteps/s, plain loop {l_rate / 1e3:.1f} k/s: "
        f"{v_rate / l_rate:.0f}x (best of {args.repeats}, one core)"
    )


if __name__ == "__main__":
    main()
