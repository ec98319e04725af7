"""Time per decision of the classical replanners against the number of cubes N.

Each decision is a full planner call from the current state (PDDL written, parsed, grounded,
searched), as the replanning baselines pay it in a closed loop. Per planner, N runs through
2, 4, 8, 16, 32 until a decision exceeds the limit (10 s); a decision past ``cap_s`` is killed
and recorded as ``> cap_s``. The decisions are taken at states along an expert episode with
failures (p = 0.2), so they are the states a replanner really meets.

Run: python bench/bench_replan_rearrange.py [--out DIR]  ->  DIR/replan_rearrange.json, .png
From Python: ``measure(...)`` returns the rows; ``plot(rows, path, extra=...)`` draws them
(bench_rearrange.py adds the learned planner's latency as ``extra``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.baselines.rearrange_replan import RearrangeReplanner
from neuroplanner.io import atomic_path
from neuroplanner.online.loop import run_episode
from neuroplanner.world.domain import Domain, State, Task
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv

NS = (2, 4, 8, 16, 32)
PLANNERS = ("pyperplan", "fd")


def _states(n: int, grid: int, k: int, seed: int) -> tuple[Task, list[State]]:
    """A task with ``n`` cubes and ``k`` states along an expert episode under failures."""
    env = RearrangeEnv(n, grid, p=0.2)
    task = random_task(env.domain, n, np.random.default_rng(seed))
    ep = run_episode(ExpertPolicy(env.domain), env, seed, task=task)
    idx = np.linspace(0, len(ep.states) - 2, k).round().astype(int)
    return task, [ep.states[i] for i in idx]


def _child(planner: str, grid: int, task: Task, state: State, optimal: bool, q: Any) -> None:
    pol = RearrangeReplanner(planner, Domain(grid), optimal)
    pol.reset(task)
    try:
        pol.act(state)
    except Exception as e:
        q.put(f"{type(e).__name__}: {e}")
        return
    q.put(pol.last_seconds)


def decision_seconds(
    planner: str, grid: int, task: Task, state: State, cap_s: float, optimal: bool = False
) -> float | None:
    """Seconds of one decision, measured inside a forked child; ``None`` past ``cap_s``."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(planner, grid, task, state, optimal, q))
    p.start()
    p.join(cap_s)
    if p.is_alive():
        p.kill()  # pyperplan in process; Fast Downward's search dies with its parent's pipe
        p.join()
        return None
    got = q.get() if not q.empty() else None
    if isinstance(got, str):
        raise RuntimeError(f"{planner} failed on a decision at N = {len(state.positions)}: {got}")
    return None if got is None else float(got)


def measure(
    planners: tuple[str, ...] = PLANNERS,
    ns: tuple[int, ...] = NS,
    grid: int = 10,
    decisions: int = 5,
    limit_s: float = 10.0,
    cap_s: float = 60.0,
    seed: int = 0,
    optimal: bool = False,
) -> list[dict[str, Any]]:
    """Per planner and N: decision times (median, min, max over ``decisions`` states); stop a
    planner after the first N where a decision exceeds ``limit_s``."""
    rows = []
    for planner in planners:
        for n in ns:
            task, states = _states(n, grid, decisions, seed + n)
            times: list[float | None] = []
            for s in states:
                times.append(decision_seconds(planner, grid, task, s, cap_s, optimal))
                if times[-1] is None or times[-1] > limit_s:
                    break  # one decision past the limit is enough: no need to wait for five
            done = [t for t in times if t is not None]
            rows.append(
                {
                    "planner": f"{planner}-replan",
                    "n_cubes": n,
                    "grid": grid,
                    "decisions": len(times),
                    "median_s": round(float(np.median(done)), 4) if done else None,
                    "min_s": round(min(done), 4) if done else None,
                    "max_s": round(max(done), 4) if done else None,
                    "killed_past_cap_s": cap_s if None in times else None,
                }
            )
            print(json.dumps(rows[-1]), flush=True)
            if None in times or max(done) > limit_s:
                break
    return rows


def plot(
    rows: list[dict[str, Any]],
    path: Path,
    extra: list[dict[str, Any]] | None = None,
    limit_s: float = 10.0,
) -> Path:
    """Time per decision against N on log-log axes, one line per planner (``extra`` rows have
    the same keys: ``planner``, ``n_cubes``, ``median_s``, ``min_s``, ``max_s``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    allrows = [*rows, *(extra or [])]
    for name in dict.fromkeys(r["planner"] for r in allrows):
        rs = [r for r in allrows if r["planner"] == name and r["median_s"] is not None]
        n = [r["n_cubes"] for r in rs]
        med = np.array([r["median_s"] for r in rs])
        err = [med - [r["min_s"] for r in rs], np.array([r["max_s"] for r in rs]) - med]
        ax.errorbar(n, med, yerr=err, marker="o", capsize=3, label=name)
        killed = [r["n_cubes"] for r in allrows if r["planner"] == name and r["median_s"] is None]
        for k in killed:
            ax.annotate(f"{name}: > cap", (k, limit_s), fontsize=8)
    ax.axhline(limit_s, color="grey", ls="--", lw=1)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("cubes N")
    ax.set_ylabel("seconds per decision (median, min-max)")
    ax.set_title("Replanning from the current state at every decision")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"), help="output directory")
    ap.add_argument("--grid", type=int, default=10, help="grid size G")
    ap.add_argument("--decisions", type=int, default=5, help="decisions timed per N")
    ap.add_argument("--limit", type=float, default=10.0, help="stop a planner past this (s)")
    ap.add_argument("--cap", type=float, default=60.0, help="kill a decision past this (s)")
    ap.add_argument("--optimal", action="store_true", help="optimal searches instead")
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS), choices=PLANNERS)
    a = ap.parse_args()
    t0, load = time.time(), os.getloadavg()
    rows = measure(
        tuple(a.planners),
        grid=a.grid,
        decisions=a.decisions,
        limit_s=a.limit,
        cap_s=a.cap,
        optimal=a.optimal,
    )
    record = {
        "rows": rows,
        "config": vars(a) | {"out": str(a.out)},
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "load_before": load,
        "load_after": os.getloadavg(),
        "wall_s": round(time.time() - t0, 1),
    }
    a.out.mkdir(parents=True, exist_ok=True)
    with atomic_path(a.out / "replan_rearrange.json") as tmp:
        tmp.write_text(json.dumps(record, indent=1))
    plot(rows, a.out / "replan_rearrange.png", limit_s=a.limit)
    print(f"wrote {a.out}/replan_rearrange.json and .png in {record['wall_s']} s")


if __name__ == "__main__":
    main()
