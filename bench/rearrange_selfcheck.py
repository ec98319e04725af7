"""Quick closed-loop self-check of a rearrangement model (greedy, no shield), far past its
training sizes, with failures and disturbances; and a scan for Done on unsolved tables.

    PYTHONPATH=src python bench/rearrange_selfcheck.py models/rearrange --episodes 200 \
        --json models/rearrange/metrics.json

Per (N, G, p, q): success rate with its Wilson 95 % lower bound, and (where the expert is run
on the same failure draws, N <= --expert-max) the ratio of the model's primitives to the expert's.
This is the model author's check, not the evaluation harness (that is ``evaluation/``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from neuroplanner.data.rearrange import random_state
from neuroplanner.online.rearrange import RearrangePlanner, load_rearrange_planner
from neuroplanner.training.rearrange import Net, expert_policy, load, rollout
from neuroplanner.world.domain import DONE, Domain, random_swap_task
from neuroplanner.world.rearrange import random_task

CELLS = [(2, 10), (4, 10), (8, 10), (16, 10), (32, 16), (64, 16), (64, 32), (128, 32)]
CONDITIONS = [(0.0, 0.0), (0.2, 0.0), (0.45, 0.0), (0.0, 0.05), (0.2, 0.05), (0.45, 0.05)]


def wilson_low(k: int, n: int, z: float = 1.96) -> float:
    if n == 0:
        return 0.0
    f = k / n
    den = 1 + z * z / n
    return (f + z * z / (2 * n) - z * math.sqrt(f * (1 - f) / n + z * z / (4 * n * n))) / den


def _rngs(seeds: list[list[int]]) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def cell(
    net: Net,
    meta: dict,
    n: int,
    g: int,
    p: float,
    q: float,
    episodes: int,
    seed: int,
    expert: bool,
    swap: bool = False,
) -> dict:
    d = Domain(g)
    rng = np.random.default_rng([seed, n, g])
    if swap:  # the thesis's task: two cubes swap cells through the temp cell
        tasks = [random_swap_task(d, rng) for _ in range(episodes)]
    else:
        tasks = [random_task(d, n, rng) for _ in range(episodes)]
    seeds = [[seed, n, g, int(p * 100), int(q * 100), i] for i in range(episodes)]
    t0 = time.perf_counter()
    pl = RearrangePlanner(net, meta, d)
    ours = rollout(d, lambda ts, _, ss: pl.act_batch(ts, ss), tasks, p, _rngs(seeds), q=q)
    row = {"n": n, "grid": g, "p": p, "q": q, "episodes": episodes}
    k = sum(e.success for e in ours)
    row |= {"success": k / episodes, "ci_low": round(wilson_low(k, episodes), 4)}
    row["seconds"] = round(time.perf_counter() - t0, 1)
    if expert:
        best = rollout(
            d, expert_policy(d), tasks, p, [np.random.default_rng(s) for s in seeds], q=q
        )
        row["steps_over_expert"] = round(
            sum(e.steps for e in ours) / max(1, sum(e.steps for e in best)), 4
        )
        row["expert_success"] = sum(e.success for e in best) / episodes
    return row


def done_scan(path: Path, n: int, g: int, states: int, seed: int) -> dict:
    pl = load_rearrange_planner(path, grid=g)
    rng = np.random.default_rng([seed, 99, n])
    bad = scanned = 0
    for _ in range(states // 100):
        task = random_task(pl.domain, n, rng)
        pl.reset(task)
        for _ in range(100):
            s = random_state(pl.domain, task, rng)
            if task.solved(s, pl.domain):
                continue
            scanned += 1
            bad += pl.act(s) == DONE
    return {"n": n, "grid": g, "unsolved_states": scanned, "done": bad}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--big-episodes", type=int, default=None, help="episodes for N >= 64")
    ap.add_argument("--swap-episodes", type=int, default=2000)
    ap.add_argument("--scan", type=int, default=20_000, help="random states per Done scan")
    ap.add_argument("--expert-max", type=int, default=32, help="run the expert up to this N")
    ap.add_argument("--cells", default=",".join(f"{n}x{g}" for n, g in CELLS), help="NxG,...")
    ap.add_argument("--no-swap", action="store_true", help="skip the swap and the Done scans")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    net, meta = load(args.model)
    rows = []
    cells = [tuple(int(v) for v in c.split("x")) for c in args.cells.split(",")]
    for n, g in cells:
        for p, q in CONDITIONS:
            k = args.big_episodes if n >= 64 and args.big_episodes else args.episodes
            r = cell(net, meta, n, g, p, q, k, args.seed, n <= args.expert_max)
            rows.append(r)
            print(json.dumps(r), flush=True)
    swap: dict = {}
    scans: list[dict] = []
    if not args.no_swap:
        swap = cell(net, meta, 2, 10, 0.6, 0.0, args.swap_episodes, args.seed, True, swap=True)
        print(json.dumps({"swap_p0.6": swap}), flush=True)
        scans = [done_scan(args.model, n, 16, args.scan, args.seed) for n in (2, 8, 32)]
    for s in scans:
        print(json.dumps({"done_scan": s}), flush=True)
    if args.json:
        out = {
            "model": meta["model"],
            "cells": rows,
            "swap": swap,
            "done_scan": scans,
            "command": "bench/rearrange_selfcheck.py "
            + " ".join(
                f"--{k.replace('_', '-')} {v}"
                for k, v in vars(args).items()
                if k not in ("model", "json")
            ),
        }
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
