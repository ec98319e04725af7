"""Mean and sd over training seeds: the first point at or above a success rate, in steps and CPU s.

Run:  python bench/rl_seeds.py docs/rl-results/mix-relcells-s*.json --at 0.98
A run that never reached ``--at`` is listed as such and left out of the mean.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--at", type=float, default=0.98, help="success rate to reach")
    a = ap.parse_args()
    reached: dict[str, list[float]] = {"steps": [], "cpu_s": [], "wall_s": []}
    for path in a.runs:
        run = json.loads(path.read_text())
        hit = next((p for p in run["curve"] if p["success"] >= a.at), None)
        last = run["curve"][-1]
        if hit is None:
            print(f"seed {run['seed']}: not reached; last point {last}")
            continue
        print(f"seed {run['seed']}: {hit}")
        for k in reached:
            reached[k].append(hit[k])
    for k, v in reached.items():
        if v:
            sd = statistics.stdev(v) if len(v) > 1 else 0.0
            print(f"{k}: mean {statistics.mean(v):.1f} sd {sd:.1f} over {len(v)} seeds")


if __name__ == "__main__":
    main()
