"""Harness speed: the learned planner's closed loop through its signature table vs decide_cells.

    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/studies/rearrange_harness_speed.py [--runs 5]

For each condition, ``--runs`` alternating runs of ``run_condition`` with
``PlannerPolicy(planner, table=True)`` and ``table=False`` (the planner's own ``decide_cells``,
the path before the table), in one process: median and min-max of wall seconds and of the
seconds inside the policy, and whether the two records are equal (same seeds, same table).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from neuroplanner.evaluation import rearrange as R
from neuroplanner.online.rearrange import load_rearrange_planner

CONDS = ((32, 16, 0.45, 0.05, 200), (128, 32, 0.45, 0.05, 50), (16, 10, 0.2, 0.05, 1000))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/rearrange")
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    pl = load_rearrange_planner(a.model)
    for n, g, p, q, e in CONDS:
        cond = R.grid_condition(n, g, p, q, e)
        t: dict[str, list[tuple[float, float]]] = {"table": [], "decide_cells": []}
        recs: dict[str, dict] = {}
        load0 = os.getloadavg()[0]
        for _ in range(a.runs):
            for name, use in (("table", True), ("decide_cells", False)):
                t0 = time.perf_counter()
                ep = R.run_condition(R.PlannerPolicy(pl, name, table=use), cond)
                t[name].append((time.perf_counter() - t0, ep.policy_seconds))
                rec = R.summarize(ep)
                recs[name] = {k: v for k, v in rec.items() if "seconds" not in k}
        row = {
            "condition": R.condition_name(cond),
            "episodes": e,
            "runs": a.runs,
            "load": [load0, os.getloadavg()[0]],
        }
        for name, v in t.items():
            w, pol = np.array(v).T
            row[name] = {
                "wall_s": [
                    round(float(np.median(w)), 3),
                    round(float(w.min()), 3),
                    round(float(w.max()), 3),
                ],
                "policy_s": [
                    round(float(np.median(pol)), 3),
                    round(float(pol.min()), 3),
                    round(float(pol.max()), 3),
                ],
            }
        row["wall_ratio"] = round(row["decide_cells"]["wall_s"][0] / row["table"]["wall_s"][0], 2)
        row["policy_ratio"] = round(
            row["decide_cells"]["policy_s"][0] / row["table"]["policy_s"][0], 2
        )
        row["same_record"] = recs["table"] == recs["decide_cells"]
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
