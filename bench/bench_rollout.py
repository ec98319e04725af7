"""Closed-loop rollout speed: wall time of ``neuroplanner rollout`` for the network alone.

Times :func:`neuroplanner.evaluation.closed_loop.closed_loop` (what ``neuroplanner rollout
RUN --episodes N --p P`` runs, after the interpreter has started: loading the planner, all N
episodes batched, the summary) ``--runs`` times, one torch thread, and prints the median and
min-max with the machine and its load before and after (``neuroplanner.timing``).
Run: python bench/bench_rollout.py [RUN] [--episodes 10000] [--p 0.2] [--runs 5]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from neuroplanner.evaluation.closed_loop import RolloutConfig, closed_loop
from neuroplanner.timing import Timing, describe, machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", default="models/swap-memory", help="model to roll out")
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--p", type=float, default=0.2)
    ap.add_argument("--runs", type=int, default=5, help="repetitions (at least 5 for a claim)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = RolloutConfig(episodes=args.episodes, p=args.p)
    before = machine()
    seconds, success = [], set()
    for _ in range(args.runs):
        t = time.perf_counter()
        report = closed_loop(args.run, cfg)
        seconds.append(time.perf_counter() - t)
        success.add(report.rows[0]["success"] if report.rows else None)
    after = machine()
    wall = Timing(tuple(seconds), "s")
    res = {
        "machine_before": before,
        "machine_after": after,
        "run": args.run,
        "episodes": args.episodes,
        "p": args.p,
        "wall_s": wall.to_dict(),
        "success_rate": sorted(success, key=str),
    }
    print(json.dumps(res, indent=2))
    print(f"machine: {describe(before)} before, load {' '.join(map(str, after['load']))} after")
    print(f"{args.episodes} episodes at p {args.p}: {wall}")


if __name__ == "__main__":
    main()
