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
from neuroplanner.world.twopandas.precheck import PreChecked, checked_view


def bench(policy: Any, env: TwoPandas, seeds: range, precheck: bool = True) -> dict[str, Any]:
    """One row: the policy's episodes on ``seeds``, their counts, wall and CPU times; with
    ``precheck`` the policy's joint actions are put to the motion layer's check first."""
    eps = []
    pol = PreChecked(policy) if precheck else policy
    view = checked_view if precheck else None
    for seed in seeds:
        t0, c0, s0 = time.perf_counter(), time.process_time(), env.scene.steps
        rec = run_episode(env, pol, seed, view=view, keep=True)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        e: dict[str, Any] = {"seed": seed, "success": rec.success, "ticks": rec.steps}
        e.update(wall_s=round(wall, 2), cpu_s=round(cpu, 2), sim_steps=env.scene.steps - s0)
        e.update({k: int(v) for k, v in rec.extras.items()})
        e["masked"] = int(getattr(pol, "masked", 0))
        e["lost"] = bool(env.lost)
        last = rec.infos[-1] if rec.infos else {}
        e["livelock"] = last.get("livelock")
        e["refused"] = sorted({w for i in rec.infos for w in i["infeasible"] if w is not None})
        eps.append(e)
        print(e, flush=True)
    n, ok = len(eps), sum(e["success"] for e in eps)
    lo, hi = wilson(ok, n)
    walls = [e["wall_s"] for e in eps]
    cpus = [e["cpu_s"] for e in eps]
    solved = [e["ticks"] for e in eps if e["success"]]
    return {
        "planner": policy.name,
        "precheck": precheck,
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
        "cpu_s_mean": round(float(np.mean(cpus)), 2),
        "cpu_s_max": round(float(np.max(cpus)), 2),
        "masked": sum(e["masked"] for e in eps),
        "failed_episodes": [
            {"seed": e["seed"], "lost": e["lost"], "livelock": e["livelock"]}
            for e in eps
            if not e["success"]
        ],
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
    ap.add_argument("--model", default=None, help="a two-arm model (path or shipped name)")
    ap.add_argument("--no-expert", action="store_true", help="only the model's row")
    ap.add_argument(
        "--no-precheck", action="store_true", help="send the policy's choices unchecked"
    )
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    env = TwoPandas(cubes=args.cubes, grid=10, split=0.6, p=args.p, feedback=False)
    policies: list[Any] = [] if args.no_expert else [TwoArmExpert(env.domain)]
    if args.model is not None:
        from neuroplanner.online.loader import load_policy

        policies.append(load_policy(args.model, domain=env.domain))
    if not policies:
        print("bench_two_pandas: nothing to run (--no-expert without --model)", file=sys.stderr)
        raise SystemExit(2)
    seeds = range(args.seed, args.seed + args.episodes)
    load0, t0 = os.getloadavg(), time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    rows = [bench(p, env, seeds, not args.no_precheck) for p in policies]
    out = {
        "command": "python bench/bench_two_pandas.py " + " ".join(sys.argv[1:]),
        "world": "neuroplanner/TwoPandas-v0",
        "cubes": args.cubes,
        "grid": 10,
        "split": 0.6,
        "p": args.p,
        "seeds": [seeds.start, seeds.stop - 1],
        "cpu": _cpu(),
        "started_utc": t0,
        "ended_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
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
