"""Batch-1 decision latency of the rearrangement planner (``act``), numpy path, one thread.

    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/rearrange_planner_latency.py models/rearrange

For each (N, G): ``--repeats`` runs of ``--decisions`` decisions on random legal states; prints
the median and the min-max over runs of the per-decision median, in ms. Beside it, in the same
run, the torch path of the same network (``decide`` on one row) as the baseline.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from neuroplanner.data.rearrange import random_state
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.training.rearrange import decide
from neuroplanner.world.rearrange import random_task


def per_decision(fn, states: list) -> float:
    ts = []
    for s in states:
        t0 = time.perf_counter()
        fn(s)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("--sizes", default="2x10,16x10,32x16,64x32,128x32", help="NxG,...")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--decisions", type=int, default=200)
    args = ap.parse_args()
    torch.set_num_threads(1)
    for size in args.sizes.split(","):
        n, g = (int(v) for v in size.split("x"))
        pl = load_rearrange_planner(args.model, grid=g)
        rng = np.random.default_rng(n)
        task = random_task(pl.domain, n, rng)
        pl.reset(task)
        states = [random_state(pl.domain, task, rng) for _ in range(args.decisions)]
        assert pl.spec is not None
        spec = pl.spec
        per_decision(pl.act, states[:20])  # warm up
        fast = [per_decision(pl.act, states) for _ in range(args.repeats)]
        slow = [
            per_decision(lambda s, net=pl.net, sp=spec: decide(net, [sp], [s]), states)
            for _ in range(args.repeats)
        ]
        row = {
            "n": n,
            "grid": g,
            "act_ms_median": round(float(np.median(fast)), 4),
            "act_ms_min_max": [round(min(fast), 4), round(max(fast), 4)],
            "torch_ms_median": round(float(np.median(slow)), 4),
            "torch_ms_min_max": [round(min(slow), 4), round(max(slow), 4)],
        }
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
