"""The two-arm tables: each policy against the CP-SAT optimum, the parallel speed-up, success
under failures and disturbances, and the CP-SAT replanner, all on the same seeds.

- :func:`optimum`: p 0: each policy's makespan over the CP-SAT optimum (mean, worst, the share
  solved in exactly the optimum), and the optimum over the lower bound;
- :func:`speedup`: each policy's mean makespan over one-arm-at-a-time's;
- :func:`success`: the expert's (and the learned policy's) success, makespan and conflicts
  over N, G, p, q and splits;
- :func:`replan`: the CP-SAT replanner beside the expert under failures (small N: it solves a
  0-1 program at every unpredicted state).

Task/episode ``i`` is seeded ``seed + i`` for every policy. ``model`` (a two-arm model folder
or a bare shipped name) joins every part beside the expert and the baselines.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from neuroplanner.baselines.twoarms import CpSatReplanner, nearest_arm, one_arm_at_a_time
from neuroplanner.baselines.twoarms_cpsat import optimal_makespan
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.world.harness import run_episode
from neuroplanner.world.policy import Policy
from neuroplanner.world.twoarms import (
    TwoArmExpert,
    TwoArmsEnv,
    initial_state,
    makespan_lower_bound,
)

Log = Callable[[dict[str, Any]], None]


def _quiet(row: dict[str, Any]) -> None:
    pass


def learned(model: str | None, env: TwoArmsEnv) -> list[Policy[Any, Any, Any]]:
    """The learned policy of ``model`` for ``env``'s table (none without a model)."""
    if model is None:
        return []
    from neuroplanner.online.twoarms import load_twoarms_planner

    return [load_twoarms_planner(model, env.domain)]


def _policies(model: str | None, env: TwoArmsEnv) -> list[Policy[Any, Any, Any]]:
    base = [TwoArmExpert(env.domain), nearest_arm(env.domain), one_arm_at_a_time(env.domain)]
    return base + learned(model, env)


def _finite(v: list[float]) -> list[float]:
    return [x for x in v if np.isfinite(x)] or [float("nan")]


def optimum(
    tasks: int,
    sizes: Sequence[int],
    grid: int,
    split: float,
    seed: int,
    limit: float,
    model: str | None = None,
    log: Log = _quiet,
) -> list[dict[str, Any]]:
    """Makespans at p 0 over the CP-SAT optimum, a row per N."""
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
            for pol in _policies(model, env):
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
        log(row)
        rows.append(row)
    return rows


def _bound(env: TwoArmsEnv, task: Any) -> int:
    return makespan_lower_bound(env.domain, task, initial_state(task))


def episodes_row(
    pol: Policy[Any, Any, Any], env: TwoArmsEnv, episodes: int, seed: int
) -> dict[str, Any]:
    """``episodes`` episodes of ``pol`` in ``env``: success, makespan, conflicts."""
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
        "lower_bound_mean": round(float(np.mean([_bound(env, e.task) for e in eps])), 2),
        "arm_conflicts": int(sum(e.extras.get("arm_conflicts", 0) for e in eps)),
        "inapplicable": int(sum(e.extras.get("inapplicable", 0) for e in eps)),
        "livelocks": int(sum(e.extras.get("livelocks", 0) for e in eps)),
    }


def speedup(
    episodes: int,
    n: int,
    grid: int,
    p: float,
    seed: int,
    model: str | None = None,
    log: Log = _quiet,
) -> dict[str, Any]:
    """Each policy's mean makespan over one-arm-at-a-time's, on the same episodes."""
    env = TwoArmsEnv(cubes=n, grid=grid, p=p)
    rows = [episodes_row(pol, env, episodes, seed) for pol in _policies(model, env)]
    base = next(r for r in rows if r["policy"] == "one-arm-at-a-time")["makespan_mean"]
    out = {
        "n_cubes": n,
        "grid": grid,
        "p": p,
        "rows": rows,
        "over_one_arm_at_a_time": {r["policy"]: round(r["makespan_mean"] / base, 3) for r in rows},
    }
    log(out)
    return out


def success(
    episodes: int,
    sizes: Sequence[tuple[int, int]],
    seed: int,
    ps: Sequence[float] = (0.0, 0.2, 0.45),
    qs: Sequence[float] = (0.0, 0.05),
    splits: Sequence[float] = (0.5, 0.6, 0.7),
    model: str | None = None,
    log: Log = _quiet,
    expert: bool = True,
) -> list[dict[str, Any]]:
    """The expert (unless ``expert`` is False) and the learned policy in every cell of
    sizes × p × q × splits."""
    rows = []
    for (n, g), p, q, split in itertools.product(sizes, ps, qs, splits):
        env = TwoArmsEnv(cubes=n, grid=g, split=split, p=p, q=q)
        t0 = time.perf_counter()
        for pol in [*([TwoArmExpert(env.domain)] if expert else []), *learned(model, env)]:
            row: dict[str, Any] = {"n_cubes": n, "grid": g, "p": p, "q": q, "split": split}
            row |= episodes_row(pol, env, episodes, seed)
            row["wall_s"] = round(time.perf_counter() - t0, 1)
            log(row)
            rows.append(row)
    return rows


def replan(
    episodes: int,
    sizes: Sequence[int],
    grid: int,
    p: float,
    seed: int,
    limit: float,
    log: Log = _quiet,
) -> list[dict[str, Any]]:
    """The CP-SAT replanner beside the expert, a row per N."""
    rows = []
    for n in sizes:
        env = TwoArmsEnv(cubes=n, grid=grid, p=p)
        cp = CpSatReplanner(env.domain, time_limit=limit)
        out: dict[str, Any] = {"n_cubes": n, "grid": grid, "p": p}
        out["expert"] = episodes_row(TwoArmExpert(env.domain), env, episodes, seed)
        out["cpsat"] = episodes_row(cp, env, episodes, seed)
        out["cpsat"] |= {
            "solves": cp.solves,
            "timed_out": cp.timed_out,
            "solve_s_median": round(float(np.median(cp.seconds)), 3),
            "solve_s_max": round(float(np.max(cp.seconds)), 3),
        }
        log(out)
        rows.append(out)
    return rows
