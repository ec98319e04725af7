"""The rearrangement benchmark: the README table, the Done scan and the N sweep in one run.

Every planner runs on the same seeded episodes (evaluation.rearrange): the learned planner
(``--model``, default models/rearrange), other object-centric designs (``--compare``), the
fixed-input N = 4 baseline (``--fixed``, N = 4 only), the optimal expert, and the pyperplan
and Fast Downward replanners on a reduced episode count (stated in the table). Shield off:
the harness executes exactly what each planner says.

Run:  python bench/bench_rearrange.py [--model DIR] [--compare DIR ...] [--fixed DIR]
      [--sweep-cubes] [--quick] [--out out/rearrange-bench]
Writes table.json / table.md, scan.json, latency.json and sweep.png (with --sweep-cubes)
under --out. Conditions run in ``--workers`` processes (default 2, the machine's cores).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation import rearrange as R
from neuroplanner.io import write_json, write_text

REPLAN_PQ = ((0.2, 0.05), (0.45, 0.05))  # the replanners' conditions (they are slow)


@dataclass(frozen=True)
class Plan:
    """Which planners to run and on how many episodes (picklable, rebuilt in each worker)."""

    model: str | None
    compare: tuple[str, ...] = ()
    fixed: str | None = None
    replanners: tuple[str, ...] = ("pyperplan", "fd")
    replan_episodes: int = 5
    replan_max_cubes: int = 4
    fd_max_cubes: int = 2  # Fast Downward pays seconds per decision even at N = 2
    other_episodes: int | None = None


_PLANNERS: dict[str, Any] = {}


def _load(path: str) -> Any:
    if path not in _PLANNERS:
        try:
            from neuroplanner.online.rearrange import load_rearrange_planner
        except ImportError:
            raise NeuroplannerError(
                "this checkout has no learned rearrangement planner (online/rearrange.py)"
            ) from None
        if not Path(path).exists():
            raise NeuroplannerError(f"no model at {path}: train one or pass --model")
        _PLANNERS[path] = load_rearrange_planner(path)
    return _PLANNERS[path]


def label(path: str) -> str:
    """A planner's name in the table: its design and directory."""
    meta = json.loads((Path(path) / "config.json").read_text())
    return f"{meta['model']['design']} ({Path(path).name})"


def entries(plan: Plan) -> list[R.Entry]:
    out: list[R.Entry] = []
    if plan.model:
        out.append(R.Entry(label(plan.model), lambda c: R.PlannerPolicy(_load(plan.model), "best")))
    for path in plan.compare:
        out.append(
            R.Entry(
                label(path),
                lambda c, p=path: R.PlannerPolicy(_load(p), p),
                max_episodes=plan.other_episodes,
            )
        )
    if plan.fixed:
        fx = plan.fixed
        out.append(
            R.Entry(
                label(fx),
                lambda c: R.PlannerPolicy(_load(fx), fx) if c.n_cubes == 4 else None,
            )
        )
    out.append(R.Entry("expert", lambda c: R.ExpertPolicy()))
    for name in plan.replanners:
        out.append(
            R.Entry(
                f"{name}-replan",
                lambda c, nm=name: _replanner(nm) if (c.p, c.q) in REPLAN_PQ else None,
                max_episodes=plan.replan_episodes,
                max_cubes=plan.fd_max_cubes if name == "fd" else plan.replan_max_cubes,
                hide_skipped=True,
            )
        )
    return out


def _replanner(name: str) -> R.RowPolicy:
    from neuroplanner.baselines.rearrange_replan import fd_replanner, pyperplan_replanner

    make = pyperplan_replanner if name == "pyperplan" else fd_replanner
    return R.RowPolicy(f"{name}-replan", make)


def _condition_rows(plan: Plan, cond: R.Condition) -> list[dict]:
    try:
        rows = R.build_table(entries(plan), [cond])
    except Exception:
        rows = []
        for ent in entries(plan):
            try:
                rows += R.build_table([ent], [cond])
            except Exception as e:
                rows.append(
                    {
                        "planner": ent.name,
                        "condition": cond.name,
                        "task": cond.task,
                        "n_cubes": cond.n_cubes,
                        "grid": cond.grid,
                        "p": cond.p,
                        "q": cond.q,
                        "skipped": True,
                        "error": f"{type(e).__name__}: {e}",
                    }
                )
    print(f"[{os.getpid()}] {cond.name}: done", file=sys.stderr, flush=True)
    return rows


def _scan(plan: Plan, who: str, n: int, g: int, states: int) -> dict:
    pol = R.ExpertPolicy() if who == "expert" else R.PlannerPolicy(_load(who), label(who))
    rec = R.done_scan(pol, n, g, states=states)
    rec["planner"] = "expert" if who == "expert" else label(who)
    print(f"[{os.getpid()}] scan {rec['planner']} N={n}: done", file=sys.stderr, flush=True)
    return rec


def _cost(c: R.Condition) -> float:
    """Rough work of a condition, to start the longest first."""
    return c.episodes * c.n_cubes * (1.0 / (1.0 - c.p))


def replan_latency(sizes: tuple[int, ...], decisions: int) -> list[dict]:
    """The replanners' seconds per decision from RWORLD's bench (same states, same caps)."""
    path = Path(__file__).with_name("bench_replan_rearrange.py")
    spec = importlib.util.spec_from_file_location("bench_replan_rearrange", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return list(mod.measure(ns=sizes, decisions=decisions))


def _record(a: argparse.Namespace, plan: Plan, rows: list[dict], t0: float, load0: Any) -> dict:
    return {
        "command": " ".join(sys.argv),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "table_seconds": round(time.time() - t0, 1),
        "plan": asdict(plan),
        "seed": R.EVAL_SEED,
        "rows": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/rearrange", help="the learned planner's directory")
    ap.add_argument("--compare", nargs="*", default=[], help="other designs' model directories")
    ap.add_argument("--fixed", default=None, help="the fixed-input N=4 baseline's directory")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per condition")
    ap.add_argument("--swap-episodes", type=int, default=10_000, help="swap at p 0.6")
    ap.add_argument("--other-episodes", type=int, default=None, help="cap for --compare designs")
    ap.add_argument("--replan-episodes", type=int, default=5, help="episodes for replanners")
    ap.add_argument("--replan-max-cubes", type=int, default=4, help="largest N for replanners")
    ap.add_argument("--fd-max-cubes", type=int, default=2, help="largest N for Fast Downward")
    ap.add_argument("--replanners", nargs="*", default=["pyperplan", "fd"])
    ap.add_argument(
        "--big-episodes", type=int, default=None, help="episodes per condition at N >= 64"
    )
    ap.add_argument("--scan-states", type=int, default=1_000_000, help="states per Done scan")
    ap.add_argument("--expert-scan-states", type=int, default=100_000, help="the expert's scan")
    ap.add_argument("--sweep-cubes", action="store_true", help="latency against N and the plot")
    ap.add_argument("--replan-json", type=Path, default=None, help="reuse replanner latencies")
    ap.add_argument("--sizes", default=None, help="only these N/G pairs, e.g. 2/10,64/16")
    ap.add_argument("--ps", default="0,0.2,0.45", help="failure probabilities, comma list")
    ap.add_argument("--qs", default="0,0.05", help="disturbance probabilities, comma list")
    ap.add_argument("--quick", action="store_true", help="100 episodes, 10^4 scan states")
    ap.add_argument("--workers", type=int, default=2, help="processes (one per core)")
    ap.add_argument("--out", type=Path, default=Path("out/rearrange-bench"))
    if "--quick" in sys.argv:  # smaller defaults; explicit flags still win
        ap.set_defaults(episodes=100, swap_episodes=1000, scan_states=10_000)
        ap.set_defaults(expert_scan_states=10_000)
    a = ap.parse_args()
    model = a.model if Path(a.model).exists() else None
    if model is None:
        print(f"no model at {a.model}: expert and replanners only", file=sys.stderr)
    plan = Plan(
        model,
        tuple(a.compare),
        a.fixed,
        tuple(a.replanners),
        a.replan_episodes,
        a.replan_max_cubes,
        a.fd_max_cubes,
        a.other_episodes,
    )
    sizes = R.SEEN + R.UNSEEN
    if a.sizes:
        sizes = tuple(tuple(int(v) for v in s.split("/")) for s in a.sizes.split(","))  # type: ignore[misc]
    ps = tuple(float(v) for v in a.ps.split(","))
    qs = tuple(float(v) for v in a.qs.split(","))
    conds = R.table_conditions(sizes, ps, qs, a.episodes, a.swap_episodes)
    if a.big_episodes:  # the machine is shared: fewer episodes where N is large, as stated
        conds = [replace(c, episodes=a.big_episodes) if c.n_cubes >= 64 else c for c in conds]
    t0, load0 = time.time(), os.getloadavg()
    names = [e.name for e in entries(plan)]
    who = ([model] if model else []) + ["expert"]
    scans = [(w, n, g) for w in who for n, g in R.SCAN_SIZES] if a.scan_states else []
    a.out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(a.workers) as pool:
        order = sorted(range(len(conds)), key=lambda i: -_cost(conds[i]))  # longest first
        jobs = {i: pool.submit(_condition_rows, plan, conds[i]) for i in order}
        scan_jobs = [
            pool.submit(
                _scan, plan, w, n, g, a.expert_scan_states if w == "expert" else a.scan_states
            )
            for w, n, g in scans
        ]
        rows = [r for i in range(len(conds)) for r in jobs[i].result()]
        record = _record(a, plan, rows, t0, load0)
        write_json(a.out / "table.json", record)  # before the scans end: nothing is lost
        write_text(a.out / "table.md", R.table_compact(rows, names) + "\n" + R.table_markdown(rows))
        scan = [j.result() for j in scan_jobs]
    if scan:
        write_json(a.out / "scan.json", {"load_after": os.getloadavg(), "scans": scan})
        write_text(a.out / "scan.md", R.scan_markdown(scan))
    if a.sweep_cubes:
        latency: list[dict] = []
        if model:
            pol = R.PlannerPolicy(_load(model), label(model))
            latency += R.latency_sweep(label(model), pol.bound, decisions=100, runs=5)
        if a.replan_json:
            latency += json.loads(a.replan_json.read_text())["rows"]
        elif a.replanners:
            latency += replan_latency((2, 4, 8, 16, 32), decisions=5)
        write_json(a.out / "latency.json", {"load_after": os.getloadavg(), "rows": latency})
        R.sweep_plot(rows, latency, a.out / "sweep.png")
    print(R.table_compact(rows, names))
    if scan:
        print(R.scan_markdown(scan))
    print(f"wrote {a.out} in {round(time.time() - t0, 1)} s (load {os.getloadavg()})")


if __name__ == "__main__":
    main()
