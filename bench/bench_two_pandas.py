"""Two Pandas (issue 20): success, arm-arm collisions, infeasible commands and wall time per
episode of the two-arm expert (and, with ``--model``, a learned two-arm policy) on
``neuroplanner/TwoPandas-v0``, N 8, G 10, split 0.6, p 0.2, the rollout's default seeds
(episode ``i`` seeded ``seed + i``, from 0).

Arm-arm collisions are counted by the env at every simulator step (``getContactPoints`` between
the two robots, ``info["arm_contacts"]``: steps with any contact); an infeasible command is one
the motion layer refused (``info["infeasible"]``, not executed). Run with
``nice -n 10`` and ``OMP_NUM_THREADS=1``:

    python bench/bench_two_pandas.py --episodes 10 --out docs/two-pandas-bench.json
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.evaluation.rollout import wilson
from neuroplanner.io import write_json
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twoarms import TwoArmExpert
from neuroplanner.world.twopandas.env import TwoPandas


def bench(policy: Any, env: TwoPandas, seeds: range) -> dict[str, Any]:
    """One row: the policy's episodes on ``seeds``, their counts and wall times."""
    eps = []
    for seed in seeds:
        t0 = time.perf_counter()
        rec = run_episode(env, policy, seed)
        wall = time.perf_counter() - t0
        e = {"seed": seed, "success": rec.success, "ticks": rec.steps, "wall_s": round(wall, 2)}
        e.update({k: int(v) for k, v in rec.extras.items()})
        eps.append(e)
        print(e, flush=True)
    n, ok = len(eps), sum(e["success"] for e in eps)
    lo, hi = wilson(ok, n)
    walls = [e["wall_s"] for e in eps]
    solved = [e["ticks"] for e in eps if e["success"]]
    return {
        "planner": policy.name,
        "episodes": n,
        "successes": ok,
        "success_pct": round(100 * ok / n, 1),
        "ci95_low_pct": round(lo, 1),
        "ci95_high_pct": round(hi, 1),
        "makespan_mean": round(float(np.mean(solved)), 2) if solved else None,
        "arm_contact_steps": sum(e.get("arm_contacts", 0) for e in eps),
        "episodes_with_arm_contact": sum(e.get("arm_contacts", 0) > 0 for e in eps),
        "arm_conflicts": sum(e.get("arm_conflicts", 0) for e in eps),
        "infeasible_sent": sum(e.get("infeasible", 0) for e in eps),
        "inapplicable_sent": sum(e.get("inapplicable", 0) for e in eps),
        "staggered_ticks": sum(e.get("staggered", 0) for e in eps),
        "failures": sum(e.get("failures", 0) for e in eps),
        "wall_s_mean": round(float(np.mean(walls)), 2),
        "wall_s_max": round(float(np.max(walls)), 2),
        "per_episode": eps,
    }


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cubes", type=int, default=8)
    ap.add_argument("--p", type=float, default=0.2)
    ap.add_argument("--model", type=Path, default=None, help="a two-arm model (else the expert)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    env = TwoPandas(cubes=args.cubes, grid=10, split=0.6, p=args.p, feedback=False)
    policies: list[Any] = [TwoArmExpert(env.domain)]
    if args.model is not None:
        from neuroplanner.online.twoarms import load_twoarms_planner

        policies.append(load_twoarms_planner(args.model, env.domain))
    seeds = range(args.seed, args.seed + args.episodes)
    load0 = os.getloadavg()
    rows = [bench(p, env, seeds) for p in policies]
    out = {
        "command": "python bench/bench_two_pandas.py " + " ".join(sys.argv[1:]),
        "world": "neuroplanner/TwoPandas-v0",
        "cubes": args.cubes,
        "grid": 10,
        "split": 0.6,
        "p": args.p,
        "cpu": _cpu(),
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "rows": rows,
    }
    for r in rows:
        print({k: v for k, v in r.items() if k != "per_episode"})
    if args.out is not None:
        write_json(args.out, out)


if __name__ == "__main__":
    main()
