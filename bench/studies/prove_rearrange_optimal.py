"""Hold the rearrangement expert to an optimal classical planner on many random tasks.

The test suite runs the same check on 201 tasks with pyperplan (A* + LM-cut) and 5 with Fast
Downward; this runs as many as you like with either and writes the counts as JSON.
Run: python bench/studies/prove_rearrange_optimal.py --planner fd --tasks 200 [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from neuroplanner.baselines.rearrange_pddl import PLANNERS, check_optimality, proof_cases
from neuroplanner.io import atomic_path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planner", choices=list(PLANNERS), default="fd", help="optimal planner")
    ap.add_argument("--tasks", type=int, default=200, help="random tasks (N <= 6, 3x3..5x5)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the task draws")
    ap.add_argument("--out", type=Path, default=Path("out/bench"), help="output directory")
    a = ap.parse_args()
    t0, load = time.time(), os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="neuroplanner-proof-") as tmp:
        out = check_optimality(a.planner, proof_cases(a.tasks, a.seed), Path(tmp))
    out |= {"seed": a.seed, "wall_s": round(time.time() - t0, 1), "load_before": load}
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"prove_rearrange_optimal_{a.planner}.json"
    with atomic_path(path) as tmp_path:
        tmp_path.write_text(json.dumps(out, indent=1))
    summary = {k: v for k, v in out.items() if k != "mismatches"}
    print(json.dumps(summary | {"mismatches": len(out["mismatches"])}))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
