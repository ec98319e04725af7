"""Mean and sd over training seeds: the first point at or above a success rate, in steps and CPU s.

Run:  python bench/rl_seeds.py docs/rl-results/mix-relcells-s*.json --at 0.98
A run that never reached ``--at`` is listed as such and left out of the mean.
``--sizes`` reads ``bench/rl_sizes.py`` JSONs instead: per condition, each seed's success and
95 % Wilson interval, and the mean ± sd of the success over the seeds.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any


def curves(paths: list[Path], at: float) -> None:
    reached: dict[str, list[float]] = {"steps": [], "cpu_s": [], "wall_s": []}
    for path in paths:
        run = json.loads(path.read_text())
        hit = next((p for p in run["curve"] if p["success"] >= at), None)
        last = run["curve"][-1]
        if hit is None:
            print(f"seed {run['seed']}: not reached; last point {last}")
            continue
        print(f"seed {run['seed']}: {hit}")
        for k in reached:
            reached[k].append(hit[k])
    print(f"reached {at}: {len(reached['steps'])} of {len(paths)} seeds")
    for k, v in reached.items():
        if v:
            sd = statistics.stdev(v) if len(v) > 1 else 0.0
            print(f"{k}: mean {statistics.mean(v):.1f} sd {sd:.1f} over {len(v)} seeds")


def sizes(paths: list[Path]) -> None:
    table: dict[str, list[tuple[Any, dict[str, Any]]]] = {}
    for path in paths:
        run = json.loads(path.read_text())
        for row in run["rows"]:
            key = f"N {row['n_cubes']} G {row['grid']} p {row['p']} q {row['q']}"
            table.setdefault(key, []).append((run["trained"]["seed"], row))
    for key, rows in table.items():
        print(key)
        for seed, row in rows:
            lo, hi = row["ci95"]
            print(
                f"  seed {seed}: {row['success']:.1f} % ({row['solved']} of {row['episodes']}), "
                f"Wilson 95 % {lo:.2f}-{hi:.2f}, {row['mean_steps']} primitives"
            )
        v = [float(r["success"]) for _, r in rows]
        sd = statistics.stdev(v) if len(v) > 1 else 0.0
        print(f"  mean {statistics.mean(v):.2f} % sd {sd:.2f} over {len(v)} seeds")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--at", type=float, default=0.98, help="success rate to reach")
    ap.add_argument("--sizes", action="store_true", help="the runs are bench/rl_sizes.py JSONs")
    a = ap.parse_args()
    if a.sizes:
        sizes(a.runs)
    else:
        curves(a.runs, a.at)


if __name__ == "__main__":
    main()
