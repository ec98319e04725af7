"""Two arms (issue 20): the expert and the baselines against the CP-SAT optimum, the parallel
speed-up, and success under failures and disturbances, all on the same seeds
(``neuroplanner.evaluation.twoarms_table``; the README's rows are ``neuroplanner reproduce
two-arms``).

Parts (each can be skipped; every number goes to stdout and to ``--out``/bench.json):
``optimum`` (p 0, G 10, N 2..6), ``speedup`` (N 16, G 10, p 0.2), ``success`` (N, G, p, q,
splits), ``replan`` (the CP-SAT replanner beside the expert). ``--model`` (a folder or a
shipped name, e.g. ``two-arms``) runs the learned policy in every part beside the others.

Run: python bench/bench_twoarms.py --out out/twoarms [--tasks 10] [--model two-arms]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from neuroplanner.evaluation import twoarms_table as T
from neuroplanner.io import write_json


def _floats(v: str) -> tuple[float, ...]:
    return tuple(float(x) for x in v.split(","))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for bench.json")
    ap.add_argument("--parts", default="optimum,speedup,success,replan", help="which parts")
    ap.add_argument("--tasks", type=int, default=10, help="tasks per N for the optimum")
    ap.add_argument("--optimum-sizes", default="2,3,4,5,6", help="N for the optimum")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per cell (speed-up)")
    ap.add_argument("--success-episodes", type=int, default=20, help="episodes per success cell")
    ap.add_argument("--success-sizes", default="2x10,8x10,16x10,64x16", help="NxG cells")
    ap.add_argument("--success-p", default="0,0.2,0.45", help="failure probabilities")
    ap.add_argument("--success-q", default="0,0.05", help="disturbance probabilities")
    ap.add_argument("--success-splits", default="0.5,0.6,0.7", help="reach splits")
    ap.add_argument(
        "--success-no-expert", action="store_true", help="success: the learned policy only"
    )
    ap.add_argument("--replan-episodes", type=int, default=10, help="episodes per replan cell")
    ap.add_argument("--replan-sizes", default="2,4", help="N for the replanner")
    ap.add_argument("--limit", type=float, default=60.0, help="CP-SAT seconds per solve")
    ap.add_argument("--seed", type=int, default=50_000, help="episode i is seeded seed + i")
    ap.add_argument("--model", default=None, help="a two-arm model folder or shipped name")
    a = ap.parse_args()
    parts = set(a.parts.split(","))
    report: dict[str, Any] = {
        "config": {k: str(v) for k, v in vars(a).items()},
        "machine": {"cpu": platform.processor() or platform.machine(), "load": os.getloadavg()},
    }

    def log(row: dict[str, Any]) -> None:
        print(json.dumps(row), flush=True)

    t0 = time.perf_counter()
    if "optimum" in parts:
        sizes = [int(s) for s in a.optimum_sizes.split(",")]
        report["optimum"] = T.optimum(a.tasks, sizes, 10, 0.6, a.seed, a.limit, a.model, log)
    if "speedup" in parts:
        report["speedup"] = T.speedup(a.episodes, 16, 10, 0.2, a.seed, a.model, log)
    if "success" in parts:
        cells = [(int(s.split("x")[0]), int(s.split("x")[1])) for s in a.success_sizes.split(",")]
        report["success"] = T.success(
            a.success_episodes,
            cells,
            a.seed,
            _floats(a.success_p),
            _floats(a.success_q),
            _floats(a.success_splits),
            a.model,
            log,
            expert=not a.success_no_expert,
        )
    if "replan" in parts:
        sizes = [int(s) for s in a.replan_sizes.split(",")]
        report["replan"] = T.replan(a.replan_episodes, sizes, 10, 0.2, a.seed, a.limit, log)
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    report["machine"]["load_end"] = os.getloadavg()
    a.out.mkdir(parents=True, exist_ok=True)
    write_json(a.out / "bench.json", report)
    print(f"wrote {a.out / 'bench.json'} in {report['wall_s']} s")


if __name__ == "__main__":
    main()
