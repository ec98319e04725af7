"""Two Pandas (issue 20): success, arm-arm collisions, infeasible commands, wall and CPU time
per episode of the two-arm expert and (``--model``, a path or a shipped name, through the one
loader) a learned two-arm policy on ``neuroplanner/TwoPandas-v0``, N 8, G 10, split 0.6, p 0.2,
the rollout's default seeds (episode ``i`` seeded ``seed + i``, from 0).

Arm-arm collisions are counted by the env at every simulator step (``getContactPoints`` between
the two robots, ``info["arm_contacts"]``: steps with any contact); an infeasible command is one
the motion layer refused (``info["infeasible"]``, not executed), the first refusal of a command
included. By default each policy is pre-checked (``twopandas/precheck.py``): its joint action is
put to the env's own check before it is sent, and a primitive the check would refuse is masked
in that arm's feedback for a new decision (``masked`` counts them); ``--no-precheck`` sends the
policy's choices as they come. Seed ranges may run side by side (``--seed 50 --episodes 50``)
and be joined with ``--merge A.json B.json --out all.json``. Run with ``nice -n 10`` and
``OMP_NUM_THREADS=1``:

    python bench/bench_two_pandas.py --model two-arms --episodes 100
        --out docs/two-pandas-bench.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.evaluation.rollout import wilson
from neuroplanner.io import write_json
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twoarms import TwoArmExpert
from neuroplanner.world.twopandas.env import TwoPandas
from neuroplanner.world.twopandas.precheck import PreChecked, checked_view


def bench(
    policy: Any,
    env: TwoPandas,
    seeds: Sequence[int],
    precheck: bool = True,
    fallback: Any = None,
) -> dict[str, Any]:
    """One row: the policy's episodes on ``seeds``, their counts, wall and CPU times; with
    ``precheck`` the policy's joint actions are put to the motion layer's check first (and a
    tick the masked policy would only wait through goes to ``fallback``, if given)."""
    eps = []
    pol = PreChecked(policy, fallback) if precheck else policy
    view = checked_view if precheck else None
    for seed in seeds:
        t0, c0, s0 = time.perf_counter(), time.process_time(), env.scene.steps
        rec = run_episode(env, pol, seed, view=view, keep=True)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        e: dict[str, Any] = {"seed": seed, "success": rec.success, "ticks": rec.steps}
        e.update(wall_s=round(wall, 2), cpu_s=round(cpu, 2), sim_steps=env.scene.steps - s0)
        e.update({k: int(v) for k, v in rec.extras.items()})
        e["masked"] = int(getattr(pol, "masked", 0))
        e["fallbacks"] = int(getattr(pol, "fallbacks", 0))
        e["lost"] = bool(env.lost)
        last = rec.infos[-1] if rec.infos else {}
        e["livelock"] = last.get("livelock")
        e["refused"] = sorted({w for i in rec.infos for w in i["infeasible"] if w is not None})
        if not rec.success and last:  # the last tick, for the cause
            e["last_tick"] = {
                "action": [str(a) for a in last["action"]],
                "outcome": last["outcome"],
                "perturbation": last["perturbation"],
                "tidied": [list(t) for t in last["tidied"]],
            }
        eps.append(e)
        print(e, flush=True)
    name = policy.name if fallback is None else f"{policy.name}+{fallback.name} fallback"
    return row(name, precheck, eps)


def row(planner: str, precheck: bool, eps: list[dict[str, Any]]) -> dict[str, Any]:
    """The row of one planner's episodes (their records as :func:`bench` writes them)."""
    n, ok = len(eps), sum(e["success"] for e in eps)
    lo, hi = wilson(ok, n)
    walls = [e["wall_s"] for e in eps]
    cpus = [e["cpu_s"] for e in eps]
    solved = [e["ticks"] for e in eps if e["success"]]
    return {
        "planner": planner,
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
        "fallback_ticks": sum(e.get("fallbacks", 0) for e in eps),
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


def merge(paths: list[Path]) -> dict[str, Any]:
    """One report from the JSONs of runs on disjoint seed ranges (shards run side by side):
    each planner's episodes joined in seed order and its row recomputed; the shards' own
    commands, times and loads kept under ``shards``."""
    parts = [json.loads(p.read_text()) for p in paths]
    first = parts[0]
    for p in parts[1:]:
        for k in ("world", "cubes", "grid", "split", "p"):
            if p[k] != first[k]:
                raise SystemExit(f"bench_two_pandas: the shards differ in {k}")
    eps: dict[tuple[str, bool], list[dict[str, Any]]] = {}
    for p in parts:
        for r in p["rows"]:
            eps.setdefault((r["planner"], r["precheck"]), []).extend(r["per_episode"])
    rows = [row(k[0], k[1], sorted(v, key=lambda e: e["seed"])) for k, v in eps.items()]
    seeds = [e["seed"] for r in rows for e in r["per_episode"]]
    shards = [
        {k: p.get(k) for k in ("command", "started_utc", "ended_utc", "load_before", "load_after")}
        for p in parts
    ]
    keep = ("world", "cubes", "grid", "split", "p", "cpu")
    return {
        "command": "python bench/bench_two_pandas.py --merge " + " ".join(map(str, paths)),
        **{k: first[k] for k in keep},
        "seeds": [min(seeds), max(seeds)],
        "shards": shards,
        "rows": rows,
    }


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
    ap.add_argument(
        "--sleeping", action="store_true", help="let cubes at rest sleep (not history-free)"
    )
    ap.add_argument("--seeds", default=None, help="these seeds (comma-separated) instead")
    ap.add_argument(
        "--fallback", action="store_true", help="the expert decides a tick the model only waits"
    )
    ap.add_argument("--merge", type=Path, nargs="+", default=None, help="shards' JSONs to join")
    args = ap.parse_args()
    if args.merge is not None:
        merged = merge(args.merge)
        for r in merged["rows"]:
            print({k: v for k, v in r.items() if k != "per_episode"})
        if args.out is not None:
            write_json(args.out, merged)
        return
    env = TwoPandas(
        cubes=args.cubes, grid=10, split=0.6, p=args.p, feedback=False, sleeping=args.sleeping
    )
    policies: list[Any] = [] if args.no_expert else [TwoArmExpert(env.domain)]
    if args.model is not None:
        from neuroplanner.online.loader import load_policy

        policies.append(load_policy(args.model, domain=env.domain))
    if not policies:
        print("bench_two_pandas: nothing to run (--no-expert without --model)", file=sys.stderr)
        raise SystemExit(2)
    seeds: Sequence[int] = range(args.seed, args.seed + args.episodes)
    if args.seeds is not None:
        seeds = [int(x) for x in args.seeds.split(",")]
    load0, t0 = os.getloadavg(), time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    fb = TwoArmExpert(env.domain) if args.fallback else None
    rows = [
        bench(p, env, seeds, not args.no_precheck, fb if p.name != "expert" else None)
        for p in policies
    ]
    out = {
        "command": "python bench/bench_two_pandas.py " + " ".join(sys.argv[1:]),
        "world": "neuroplanner/TwoPandas-v0",
        "cubes": args.cubes,
        "grid": 10,
        "split": 0.6,
        "p": args.p,
        "sleeping": args.sleeping,
        "seeds": list(seeds) if args.seeds else [seeds[0], seeds[-1]],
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
