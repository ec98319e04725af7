"""The rearrangement benchmark: the README table, the Done scan and the latency sweep in one run.

Every planner runs on the same seeded episodes (evaluation.rearrange): the learned planner
(``--model``, default models/rearrange), other object-centric designs (``--compare``), the
fixed-input N = 4 baseline (``--fixed``, N = 4 only), the optimal expert, and the pyperplan
and Fast Downward replanners on the first ``--replan-episodes`` episodes of their conditions
(stated in the table). Shield off: the harness executes exactly what each planner says.

Then, in the same process, the time per batch-1 decision against N: the learned planner and
the replanners (a full parse + ground + search per decision) at each N in turn, each
replanner until its decisions exceed 10 s.

Run:  python bench/bench_rearrange.py --model models/rearrange --compare models/rearrange-deepset
      --fixed models/rearrange-flat --out out/rearrange-bench       (the whole table)
      python bench/bench_rearrange.py --quick ...                   (100 episodes, smaller)
Writes table.json / table.md, scan.json / scan.md, latency.json, latency.png (time per
decision against N) and sweep.png (success and latency against N) under --out, and
bench.json (wall and CPU seconds, load). Conditions run in ``--workers`` processes (default 2,
the machine's cores), the latency sweep in this process after them.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation import rearrange as R
from neuroplanner.experiments.published import CROWDED  # the crowded tables' N/G
from neuroplanner.io import write_json, write_text
from neuroplanner.world.harness import Condition as HarnessCondition

REPLAN_PQ = ((0.2, 0.05), (0.45, 0.05))  # the replanners' conditions (they are slow)


@dataclass(frozen=True)
class Plan:
    """Which planners to run and on how many episodes (picklable, rebuilt in each worker)."""

    model: str | None
    compare: tuple[str, ...] = ()
    fixed: str | None = None
    replanners: tuple[str, ...] = ("pyperplan", "fd")
    replan_episodes: int = 20
    replan_max_cubes: int = 4
    fd_max_cubes: int = 2  # Fast Downward pays seconds per decision even at N = 2
    other_episodes: int | None = None
    other_max_cubes: int | None = None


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
                max_cubes=plan.other_max_cubes,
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


def _condition_rows(plan: Plan, cond: HarnessCondition, only: str | None = None) -> list[dict]:
    """The rows of ``cond`` for every planner but the replanners, or (``only``) for one of
    them: the replanners are slow, so they run as jobs of their own beside the rest."""
    replan = {f"{nm}-replan" for nm in plan.replanners}
    ents = [e for e in entries(plan) if (e.name == only if only else e.name not in replan)]
    try:
        rows = R.build_table(ents, [cond])
    except Exception:
        rows = []
        for ent in ents:
            try:
                rows += R.build_table([ent], [cond])
            except Exception as e:
                rows.append(
                    {
                        **R.condition_row(cond, ent.name),
                        "skipped": True,
                        "error": f"{type(e).__name__}: {e}",
                    }
                )
    print(
        f"[{os.getpid()}] {R.condition_name(cond)} {only or ''}: done", file=sys.stderr, flush=True
    )
    return rows


def _scan(plan: Plan, who: str, n: int, g: int, states: int) -> dict:
    pol = R.ExpertPolicy() if who == "expert" else R.PlannerPolicy(_load(who), label(who))
    rec = R.done_scan(pol, n, g, states=states)
    rec["planner"] = "expert" if who == "expert" else label(who)
    print(f"[{os.getpid()}] scan {rec['planner']} N={n}: done", file=sys.stderr, flush=True)
    return rec


def _cost(c: HarnessCondition, only: str | None = None) -> float:
    """Rough work of a job, to start the longest first (a replanner decision costs about
    10^4 times a learned one)."""
    if only:
        return 1e4 * min(c.episodes, 20) * c.n_cubes**2 / (1.0 - c.p) * (4 if "fd" in only else 1)
    return c.episodes * c.n_cubes * (1.0 / (1.0 - c.p))


def _replan_jobs(plan: Plan, conds: list[HarnessCondition]) -> list[tuple[int, str]]:
    """(condition index, replanner name) for every condition a replanner runs on."""
    out = []
    for name in plan.replanners:
        cap = plan.fd_max_cubes if name == "fd" else plan.replan_max_cubes
        for i, c in enumerate(conds):
            if c.task == "rearrange" and (c.p, c.q) in REPLAN_PQ and c.n_cubes <= cap:
                out.append((i, f"{name}-replan"))
    return out


def _replan_module() -> Any:
    path = Path(__file__).with_name("bench_replan_rearrange.py")
    spec = importlib.util.spec_from_file_location("bench_replan_rearrange", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def latency_rows(
    model: str | None,
    replanners: tuple[str, ...],
    sizes: tuple[int, ...] = (2, 4, 8, 16, 32, 64, 128),
    replan_sizes: tuple[int, ...] = (2, 4, 8, 16, 32),
    decisions: int = 100,
    runs: int = 5,
    replan_decisions: int = 5,
    limit_s: float = 10.0,
) -> list[dict]:
    """Seconds per decision against N, every planner at one N before the next N (so all see
    the same machine state): the learned planner at batch 1 (median and min-max over ``runs``
    of the mean over ``decisions``), each replanner over ``replan_decisions`` states along an
    expert episode, on the same grid (``R.SWEEP_GRID``), until its decisions exceed
    ``limit_s``. Each row records the load average when it was taken."""
    mod = _replan_module() if replanners else None
    alive = list(replanners)
    rows: list[dict] = []
    for n in sizes:
        g = R.SWEEP_GRID.get(n, 32)
        if model:
            pol = R.PlannerPolicy(_load(model), label(model))
            rec = R.latency_sweep(label(model), pol.bound, (n,), decisions, runs)[0]
            rows.append({**rec, "load": round(os.getloadavg()[0], 2)})
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        for name in list(alive):
            if n not in replan_sizes:
                continue
            rec = mod.measure((name,), (n,), g, replan_decisions, limit_s)[0]
            rows.append({**rec, "load": round(os.getloadavg()[0], 2)})
            over = rec["median_s"] is None or (rec["max_s"] or 0.0) > limit_s
            if over:
                alive.remove(name)  # past the limit: larger N only takes longer
    return rows


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its finished children (the workers, the planners)."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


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


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="models/rearrange", help="the learned planner's directory")
    ap.add_argument("--compare", nargs="*", default=[], help="other designs' model directories")
    ap.add_argument("--fixed", default=None, help="the fixed-input N=4 baseline's directory")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per condition")
    ap.add_argument("--swap-episodes", type=int, default=10_000, help="swap at p 0.6")
    ap.add_argument("--other-episodes", type=int, default=None, help="cap for --compare designs")
    ap.add_argument("--other-max-cubes", type=int, default=None, help="largest N for --compare")
    ap.add_argument(
        "--crowded",
        action="store_true",
        help="add the crowded tables (N/G 7/3, 8/3, 14/4, 15/4 at p 0.2, 0.45)",
    )
    ap.add_argument("--replan-episodes", type=int, default=20, help="episodes for replanners")
    ap.add_argument("--replan-max-cubes", type=int, default=4, help="largest N for pyperplan")
    ap.add_argument("--fd-max-cubes", type=int, default=2, help="largest N for Fast Downward")
    ap.add_argument("--replanners", nargs="*", default=["pyperplan", "fd"])
    ap.add_argument(
        "--big-episodes", type=int, default=None, help="episodes per condition at N >= 64"
    )
    ap.add_argument("--scan-states", type=int, default=1_000_000, help="states per Done scan")
    ap.add_argument("--expert-scan-states", type=int, default=100_000, help="the expert's scan")
    ap.add_argument("--no-latency", action="store_true", help="skip the latency sweep")
    ap.add_argument("--sweep-cubes", action="store_true", help="(the default now; kept)")
    ap.add_argument("--latency-runs", type=int, default=5, help="runs of the learned sweep")
    ap.add_argument("--replan-decisions", type=int, default=5, help="states per replanner N")
    ap.add_argument("--replan-sizes", default="2,4,8,16,32", help="N for the replanners' sweep")
    ap.add_argument("--sizes", default=None, help="only these N/G pairs, e.g. 2/10,64/16")
    ap.add_argument("--ps", default="0,0.2,0.45", help="failure probabilities, comma list")
    ap.add_argument("--qs", default="0,0.05", help="disturbance probabilities, comma list")
    ap.add_argument("--quick", action="store_true", help="100 episodes, 10^4 scan states")
    ap.add_argument("--workers", type=int, default=2, help="processes (one per core)")
    ap.add_argument("--out", type=Path, default=Path("out/rearrange-bench"))
    if "--quick" in sys.argv:  # smaller defaults; explicit flags still win
        ap.set_defaults(episodes=100, swap_episodes=1000, scan_states=10_000)
        ap.set_defaults(expert_scan_states=10_000, replan_episodes=3, latency_runs=2)
        ap.set_defaults(replan_decisions=2, replan_sizes="2,4")
    return ap.parse_args()


def main() -> None:
    a = _args()
    model = a.model if a.model != "none" and Path(a.model).exists() else None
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
        a.other_max_cubes,
    )
    sizes = R.SEEN + R.UNSEEN
    if a.sizes:
        sizes = tuple(tuple(int(v) for v in s.split("/")) for s in a.sizes.split(","))  # type: ignore[misc]
    ps = tuple(float(v) for v in a.ps.split(","))
    qs = tuple(float(v) for v in a.qs.split(","))
    conds = R.table_conditions(sizes, ps, qs, a.episodes, a.swap_episodes)
    if a.crowded:  # outside the buffer block's reach: online.crowded decides the parking
        conds += [
            R.grid_condition(n, g, p, q, a.episodes)
            for n, g in CROWDED
            for p in (0.2, 0.45)
            for q in qs
        ]
    if a.big_episodes:  # the machine is shared: fewer episodes where N is large, as stated
        conds = [
            replace(c, seeds=tuple(range(c.seed, c.seed + a.big_episodes)))
            if c.n_cubes >= 64
            else c
            for c in conds
        ]
    t0, load0, cpu0 = time.time(), os.getloadavg(), _cpu_seconds()
    names = [e.name for e in entries(plan)]
    who = ([model] if model else []) + ["expert"]
    scans = [(w, n, g) for w in who for n, g in R.SCAN_SIZES] if a.scan_states else []
    a.out.mkdir(parents=True, exist_ok=True)
    jobs_of = [(i, None) for i in range(len(conds))] + _replan_jobs(plan, conds)
    jobs_of.sort(key=lambda j: -_cost(conds[j[0]], j[1]))  # longest first
    with ProcessPoolExecutor(a.workers) as pool:
        jobs = {j: pool.submit(_condition_rows, plan, conds[j[0]], j[1]) for j in jobs_of}
        scan_jobs = [
            pool.submit(
                _scan, plan, w, n, g, a.expert_scan_states if w == "expert" else a.scan_states
            )
            for w, n, g in scans
        ]
        done = {j: f.result() for j, f in jobs.items()}
        rows = [
            r
            for i in range(len(conds))
            for j in [(i, None), *[(i, f"{nm}-replan") for nm in plan.replanners]]
            for r in done.get(j, [])
        ]
        record = _record(a, plan, rows, t0, load0)
        write_json(a.out / "table.json", record)  # before the scans end: nothing is lost
        write_text(a.out / "table.md", R.table_compact(rows, names) + "\n" + R.table_markdown(rows))
        scan = [j.result() for j in scan_jobs]
    t_table = time.time() - t0
    if scan:
        write_json(a.out / "scan.json", {"load_after": os.getloadavg(), "scans": scan})
        write_text(a.out / "scan.md", R.scan_markdown(scan))
    latency: list[dict] = []
    if not a.no_latency:
        t1 = time.time()
        latency = latency_rows(
            model,
            tuple(a.replanners),
            replan_sizes=tuple(int(v) for v in a.replan_sizes.split(",")),
            runs=a.latency_runs,
            replan_decisions=a.replan_decisions,
        )
        write_json(
            a.out / "latency.json",
            {
                "load_before": [round(x, 2) for x in load0],
                "load_after": [round(x, 2) for x in os.getloadavg()],
                "seconds": round(time.time() - t1, 1),
                "rows": latency,
            },
        )
        write_text(a.out / "latency.md", latency_markdown(latency))
        _replan_module().plot([], a.out / "latency.png", extra=latency)
        R.sweep_plot(rows, latency, a.out / "sweep.png")
    bench = {
        "command": " ".join(sys.argv),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "wall_seconds": round(time.time() - t0, 1),
        "table_and_scan_seconds": round(t_table, 1),
        "cpu_seconds": round(_cpu_seconds() - cpu0, 1),
    }
    write_json(a.out / "bench.json", bench)
    print(R.table_compact(rows, names))
    if scan:
        print(R.scan_markdown(scan))
    if latency:
        print(latency_markdown(latency))
    print(f"wrote {a.out}: {json.dumps(bench)}")


def _ms(s: float | None) -> str:
    if s is None:
        return "—"
    return f"{s * 1e3:.3g} ms" if s < 1.0 else f"{s:.3g} s"


def latency_markdown(rows: list[dict]) -> str:
    """Time per decision against N: one row per N, one column per planner (median, min-max)."""
    names = list(dict.fromkeys(r["planner"] for r in rows))
    ns = sorted({r["n_cubes"] for r in rows})
    head = "| N | grid | " + " | ".join(names) + " |\n|---|---|" + "---|" * len(names) + "\n"
    out = []
    for n in ns:
        cells, grid = [], ""
        for nm in names:
            r = next((r for r in rows if r["planner"] == nm and r["n_cubes"] == n), None)
            if r is None:
                cells.append("—")
                continue
            grid = str(r["grid"])
            if r["median_s"] is None:
                cells.append(f"> {r.get('killed_past_cap_s')} s (killed)")
            else:
                cells.append(
                    f"{_ms(r['median_s'])} ({_ms(r['min_s'])}–{_ms(r['max_s'])}; load {r['load']})"
                )
        out.append(f"| {n} | {grid} | " + " | ".join(cells) + " |")
    return head + "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
