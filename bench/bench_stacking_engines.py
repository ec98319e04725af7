"""Seconds per task of the learned blocksworld planner by engine (numpy, native, incremental),
the same tasks in the same run, and whether the plans are the same.

    PYTHONPATH=src OMP_NUM_THREADS=1 taskset -c 1 python bench/bench_stacking_engines.py \\
        --ipc-ids 28,29,30 --sizes 1000,2000 --out docs/stacking-engines.json

Tasks: the IPC 2023 hard test tasks by id (regenerated from the published seeds into a
temporary folder) and tasks of the IPC generator's distribution at other sizes
(:func:`~neuroplanner.world.stacking.ipc2023.problem_text`, seed ``--seed + n``: 10,000 on, no
IPC task's seed). Each task is planned once per engine, the engines in turn, each with a
fresh policy (``load_stack_policy(model, engine=...)``); the plan must be the first engine's
action for action (the run stops with an error otherwise). Time is the plan's wall clock
(``policy_plan``: every decision, graph, readout and guard), process CPU beside it. With
``--validate`` every plan is checked by the world's independent validator (unified-planning),
outside the timing. ``--profile`` writes a cProfile of each task's first engine to OUT's
folder.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from pathlib import Path

from neuroplanner.baselines.stacking import policy_plan
from neuroplanner.online.stacking import ENGINES, load_stack_policy
from neuroplanner.world.stacking import ipc2023 as ipc
from neuroplanner.world.stacking.pddl_io import plan_text, read_task, validate


def _tasks(ids: list[int], sizes: list[int], seed: int, work: Path) -> list[tuple[str, Path]]:
    hard = next(s for s in ipc.TEST_SETS if s.folder.endswith("hard"))
    ipc.write_tasks(work, (hard,))
    out = [(ipc.task_name(hard.folder, k), work / ipc.task_name(hard.folder, k)) for k in ids]
    for n in sizes:
        path = work / f"own-{n}.pddl"
        path.write_text(ipc.problem_text(n, 1, seed + n, "own"))
        out.append((f"own-{n} (seed {seed + n})", path))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="blocksworld", help="model directory or shipped name")
    ap.add_argument("--engines", default=",".join(ENGINES), help="comma list, first = reference")
    ap.add_argument("--ipc-ids", default="28,29,30", help="IPC hard ids (1-30; '' for none)")
    ap.add_argument("--sizes", default="1000,2000", help="own sizes ('' for none)")
    ap.add_argument("--seed", type=int, default=10_000, help="own task of n blocks: seed + n")
    ap.add_argument("--validate", action="store_true", help="validate every plan")
    ap.add_argument("--profile", action="store_true", help="cProfile each task's first engine")
    ap.add_argument("--out", type=Path, default=None, help="results JSON")
    a = ap.parse_args()

    def ints(s: str) -> list[int]:
        return [int(x) for x in s.split(",") if x.strip()]

    engines = [e for e in a.engines.split(",") if e]
    work = Path(tempfile.mkdtemp(prefix="stack-engines-"))
    rows = []
    for name, path in _tasks(ints(a.ipc_ids), ints(a.sizes), a.seed, work):
        pt = read_task(work / "domain.pddl", path)
        row: dict = {"task": name, "blocks": pt.task.n}
        ref = None
        for k, engine in enumerate(engines):
            pol = load_stack_policy(a.model, engine=engine)
            prof = cProfile.Profile() if a.profile and k == 0 else None
            c0, t0 = time.process_time(), time.perf_counter()
            if prof is not None:
                prof.enable()
            plan = policy_plan(pol, pt.task)
            if prof is not None:
                prof.disable()
            secs, cpu = time.perf_counter() - t0, time.process_time() - c0
            if ref is None:
                ref = plan
            elif plan != ref:
                raise SystemExit(f"{name}: engine {engine}'s plan differs from {engines[0]}'s")
            row[engine] = {"seconds": round(secs, 3), "cpu_seconds": round(cpu, 3),
                           "cost": len(plan), "loop_guard": pol.avoided}  # fmt: skip
            if engine == "incremental" and pol._inc is not None:
                row[engine]["recomputed"] = round(pol._inc.computed / max(pol._inc.full, 1), 4)
            if a.validate:
                why = validate(work / "domain.pddl", path, plan_text(pt, plan))
                row[engine]["valid"] = why is None
            if prof is not None and a.out is not None:
                stem = a.out.with_suffix("").name
                pstats.Stats(prof).dump_stats(a.out.parent / f"{stem}-{pt.task.n}.prof")
        row["decisions"] = len(ref or []) + 1
        for e in engines[1:]:
            row[f"{engines[0]}/{e}"] = round(row[engines[0]]["seconds"] / row[e]["seconds"], 2)
        print(json.dumps(row), flush=True)
        rows.append(row)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        res = {"model": a.model, "engines": engines, "seed": a.seed, "tasks": rows}
        a.out.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
