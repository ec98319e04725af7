"""Two arms (issue 20): the expert and the baselines against the CP-SAT optimum, the parallel
speed-up, and success under failures and disturbances, all on the same seeds.

Parts (each can be skipped; every number goes to stdout and to ``--out``/bench.json):

- ``optimum``: p 0, G 10, N 2..6: each policy's makespan over the CP-SAT optimum (mean,
  worst), and the lower bound's gap to the optimum;
- ``speedup``: N 16, G 10, p 0.2: mean makespan of each policy over one-arm-at-a-time's;
- ``success``: the expert's success, makespan and conflicts over N, G, p, q and splits;
- ``replan``: the CP-SAT replanner beside the expert under failures (small N: it solves a
  0-1 program at every unpredicted state).

With ``--model DIR`` the learned policy (``neuroplanner train --task two-arms``) runs in
every part beside the others.

Run: python bench/bench_twoarms.py --out out/twoarms [--tasks 10] [--episodes 100] [--model DIR]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.baselines.twoarms import CpSatReplanner, nearest_arm, one_arm_at_a_time
from neuroplanner.baselines.twoarms_cpsat import optimal_makespan
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.io import write_json
from neuroplanner.world.harness import run_episode
from neuroplanner.world.policy import Policy
from neuroplanner.world.twoarms import (
    TwoArmExpert,
    TwoArmsEnv,
    initial_state,
    makespan_lower_bound,
)

MODEL: Path | None = None  # --model: the learned policy joins every part


def _learned(env: TwoArmsEnv) -> list[Policy[Any, Any, Any]]:
    if MODEL is None:
        return []
    from neuroplanner.online.twoarms import load_twoarms_planner

    return [load_twoarms_planner(MODEL, env.domain)]


def _policies(env: TwoArmsEnv) -> list[Policy[Any, Any, Any]]:
    base = [TwoArmExpert(env.domain), nearest_arm(env.domain), one_arm_at_a_time(env.domain)]
    return base + _learned(env)


def _finite(v: list[float]) -> list[float]:
    return [x for x in v if np.isfinite(x)] or [float("nan")]


def optimum(
    tasks: int, sizes: list[int], grid: int, split: float, seed: int, limit: float
) -> list[dict]:
    """Makespans at p 0 over the CP-SAT optimum, per N."""
    rows = []
    for n in sizes:
        env = TwoArmsEnv(cubes=n, grid=grid, split=split)
        ratios: dict[str, list[float]] = {}
        lb_gap, solve_s, unproved = [], [], 0
        for i in range(tasks):
            env.reset(seed=seed + i)
            assert env.task is not None
            task, start = env.task, initial_state(env.task)
            opt = optimal_makespan(env.domain, task, start, time_limit=limit)
            solve_s.append(opt.seconds)
            unproved += not opt.optimal
            lb_gap.append(opt.makespan / max(1, makespan_lower_bound(env.domain, task, start)))
            for pol in _policies(env):
                ep = run_episode(env, pol, seed=seed + i, task=task, keep=True)
                ratio = ep.steps / max(1, opt.makespan) if ep.success else float("inf")
                ratios.setdefault(pol.name, []).append(ratio)
        row = {
            "n_cubes": n,
            "grid": grid,
            "split": split,
            "tasks": tasks,
            "unproved": unproved,
            "cpsat_s_median": round(float(np.median(solve_s)), 2),
            "cpsat_s_max": round(float(np.max(solve_s)), 2),
            "optimum_over_lower_bound_mean": round(float(np.mean(lb_gap)), 3),
            **{
                f"{k}_over_optimum": {
                    "mean": round(float(np.mean(_finite(v))), 3),
                    "worst": round(float(np.max(_finite(v))), 3),
                    "optimal_share": round(float(np.mean(np.isclose(v, 1.0))), 3),
                    "unsolved": int(np.sum(np.isinf(v))),
                }
                for k, v in ratios.items()
            },
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def _episodes(
    pol: Policy[Any, Any, Any], env: TwoArmsEnv, episodes: int, seed: int
) -> dict[str, Any]:
    eps = [run_episode(env, pol, seed=seed + i, keep=True) for i in range(episodes)]
    ok = sum(e.success for e in eps)
    lo, _ = wilson(ok, episodes)
    span = np.array([e.steps for e in eps if e.success] or [0])
    return {
        "policy": pol.name,
        "success": ok,
        "episodes": episodes,
        "success_wilson95_low_pct": round(lo, 2),
        "makespan_mean": round(float(span.mean()), 2),
        "makespan_max": int(span.max()),
        "lower_bound_mean": round(float(np.mean([e.lower_bound for e in eps])), 2),
        "arm_conflicts": sum(e.arm_conflicts for e in eps),
        "inapplicable": sum(e.inapplicable for e in eps),
    }


def speedup(episodes: int, n: int, grid: int, p: float, seed: int) -> dict:
    env = TwoArmsEnv(cubes=n, grid=grid, p=p)
    rows = [_episodes(pol, env, episodes, seed) for pol in _policies(env)]
    base = next(r for r in rows if r["policy"] == "one-arm-at-a-time")["makespan_mean"]
    out = {
        "n_cubes": n,
        "grid": grid,
        "p": p,
        "rows": rows,
        "over_one_arm_at_a_time": {r["policy"]: round(r["makespan_mean"] / base, 3) for r in rows},
    }
    print(json.dumps(out), flush=True)
    return out


def success(
    episodes: int,
    sizes: list[tuple[int, int]],
    seed: int,
    ps: tuple[float, ...] = (0.0, 0.2, 0.45),
    qs: tuple[float, ...] = (0.0, 0.05),
    splits: tuple[float, ...] = (0.5, 0.6, 0.7),
) -> list[dict]:
    rows = []
    for (n, g), p, q, split in itertools.product(sizes, ps, qs, splits):
        env = TwoArmsEnv(cubes=n, grid=g, split=split, p=p, q=q)
        t0 = time.perf_counter()
        for pol in [TwoArmExpert(env.domain), *_learned(env)]:
            row = {"n_cubes": n, "grid": g, "p": p, "q": q, "split": split}
            row |= _episodes(pol, env, episodes, seed)
            row["wall_s"] = round(time.perf_counter() - t0, 1)
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def replan(
    episodes: int, sizes: list[int], grid: int, p: float, seed: int, limit: float
) -> list[dict]:
    rows = []
    for n in sizes:
        env = TwoArmsEnv(cubes=n, grid=grid, p=p)
        cp = CpSatReplanner(env.domain, time_limit=limit)
        out = {"n_cubes": n, "grid": grid, "p": p}
        out["expert"] = _episodes(TwoArmExpert(env.domain), env, episodes, seed)
        out["cpsat"] = _episodes(cp, env, episodes, seed)
        out["cpsat"] |= {
            "solves": cp.solves,
            "timed_out": cp.timed_out,
            "solve_s_median": round(float(np.median(cp.seconds)), 3),
            "solve_s_max": round(float(np.max(cp.seconds)), 3),
        }
        print(json.dumps(out), flush=True)
        rows.append(out)
    return rows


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
    ap.add_argument("--replan-episodes", type=int, default=10, help="episodes per replan cell")
    ap.add_argument("--replan-sizes", default="2,4", help="N for the replanner")
    ap.add_argument("--limit", type=float, default=60.0, help="CP-SAT seconds per solve")
    ap.add_argument("--seed", type=int, default=50_000, help="episode i is seeded seed + i")
    ap.add_argument("--model", type=Path, default=None, help="a trained two-arm policy folder")
    a = ap.parse_args()
    global MODEL
    MODEL = a.model
    parts = set(a.parts.split(","))
    report: dict[str, Any] = {
        "config": {k: str(v) for k, v in vars(a).items()},
        "machine": {"cpu": platform.processor() or platform.machine(), "load": os.getloadavg()},
    }
    t0 = time.perf_counter()
    if "optimum" in parts:
        sizes = [int(s) for s in a.optimum_sizes.split(",")]
        report["optimum"] = optimum(a.tasks, sizes, 10, 0.6, a.seed, a.limit)
    if "speedup" in parts:
        report["speedup"] = speedup(a.episodes, 16, 10, 0.2, a.seed)
    if "success" in parts:
        cells = [tuple(int(v) for v in s.split("x")) for s in a.success_sizes.split(",")]
        floats = lambda v: tuple(float(x) for x in v.split(","))  # noqa: E731
        report["success"] = success(
            a.success_episodes,
            cells,  # type: ignore[arg-type]
            a.seed,
            floats(a.success_p),
            floats(a.success_q),
            floats(a.success_splits),
        )
    if "replan" in parts:
        sizes = [int(s) for s in a.replan_sizes.split(",")]
        report["replan"] = replan(a.replan_episodes, sizes, 10, 0.2, a.seed, a.limit)
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    report["machine"]["load_end"] = os.getloadavg()
    a.out.mkdir(parents=True, exist_ok=True)
    write_json(a.out / "bench.json", report)
    print(f"wrote {a.out / 'bench.json'} in {report['wall_s']} s")


if __name__ == "__main__":
    main()
