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
outside the timing. ``--bound`` adds the expert's plan cost and the proven lower bound
(:func:`~neuroplanner.world.stacking.expert.lower_bound`, the packing bound; with
``--lb-rounds R`` > 0 also the LP hitting-set bound of ``R`` separation rounds, the IPC table's
``lb_strong``: ~50 s of CPU at 1,000 blocks, not done in 9 minutes at 2,000), outside the
timing, and each engine's cost over them. ``--profile`` writes a cProfile of each task's first
engine to OUT's folder. ``--spread K,...`` runs only :func:`spread` on the first task.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import tempfile
import time
from pathlib import Path

import numpy as np

from neuroplanner.baselines.stacking import policy_plan
from neuroplanner.networks.atoms_stacking import GoalArrays, stack_graph
from neuroplanner.online.atoms_native import Atoms
from neuroplanner.online.stacking import ENGINES, load_stack_policy
from neuroplanner.world.stacking import ipc2023 as ipc
from neuroplanner.world.stacking.expert import expert_plan, lower_bound
from neuroplanner.world.stacking.hitting import strong_lower_bound
from neuroplanner.world.stacking.pddl_io import plan_text, read_task, validate
from neuroplanner.world.stacking.state import StackTask, apply


def _tasks(ids: list[int], sizes: list[int], seed: int, work: Path) -> list[tuple[str, Path]]:
    hard = next(s for s in ipc.TEST_SETS if s.folder.endswith("hard"))
    ipc.write_tasks(work, (hard,))
    out = [(ipc.task_name(hard.folder, k), work / ipc.task_name(hard.folder, k)) for k in ids]
    for n in sizes:
        path = work / f"own-{n}.pddl"
        path.write_text(ipc.problem_text(n, 1, seed + n, "own"))
        out.append((f"own-{n} (seed {seed + n})", path))
    return out


def bounds(task: StackTask, lb_rounds: int) -> dict:
    """The expert's plan cost and the proven lower bound (the LP one where ``lb_rounds`` > 0,
    else the packing one, as ``bound``), with the CPU seconds each took."""
    c0 = time.process_time()
    out: dict = {"expert_cost": len(expert_plan(task, task.init))}
    c1 = time.process_time()
    out["lb_packing"] = lower_bound(task, task.init)
    c2 = time.process_time()
    out["bound"] = out["lb_packing"]
    if lb_rounds > 0:
        out["lb_strong"] = out["bound"] = strong_lower_bound(task, task.init, lb_rounds)
    out["cpu_seconds"] = {"expert": round(c1 - c0, 2), "lb_packing": round(c2 - c1, 2),
                          "lb_strong": round(time.process_time() - c2, 2)}  # fmt: skip
    out["expert/bound"] = round(out["expert_cost"] / max(out["bound"], 1), 4)
    return out


def spread(model: str, task: StackTask, at: list[int]) -> list[dict]:
    """Why the incremental pass cannot save more: along the policy's own plan, at decision
    ``k`` of ``at`` against decision ``k - 2`` (the same hand), every round's count of objects
    whose embedding differs (bit for bit, and by more than 1e-6 and 1e-4), the objects whose
    atoms differ, and how many objects are at a fixed point (the same bits as the round
    before) in decision ``k``'s pass."""
    pol = load_stack_policy(model, engine="native")
    assert pol._native is not None
    pol.reset(task)
    s, passes, out = task.init, {}, []
    for k in range(max(at) + 1):
        if k in at or k + 2 in at:
            g = stack_graph(pol.net.cfg, task, s, pol.goal)
            H = np.zeros((g.rounds + 1, g.n, pol.net.cfg.hidden), np.float32)
            seed = np.ones(g.n + 1, np.uint8)
            pol._native.run(g, Atoms.of(g), g.rounds, H, 0, True, seed)
            passes[k] = (g, H)
        s = apply(s, pol.act(s))
    for k in at:
        (g0, h0), (g1, h1) = passes[k - 2], passes[k]
        r = min(g0.rounds, g1.rounds)
        diff = np.abs(h1[: r + 1] - h0[: r + 1]).max(2)  # (rounds + 1, n)
        fixed = (h1[1:] == h1[:-1]).all(2).sum(1)  # per round of decision k
        out.append({"decision": k, "rounds": r, "objects": g1.n,
                    "atoms_changed_objects": int((diff[1] > 0).sum()),
                    "differ": [int(x) for x in (diff[1:] > 0).sum(1)],
                    "differ_1e-6": [int(x) for x in (diff[1:] > 1e-6).sum(1)],
                    "differ_1e-4": [int(x) for x in (diff[1:] > 1e-4).sum(1)],
                    "fixed_points": [int(x) for x in fixed]})  # fmt: skip
        print(json.dumps({k: v for k, v in out[-1].items() if not isinstance(v, list)}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="blocksworld", help="model directory or shipped name")
    ap.add_argument("--engines", default=",".join(ENGINES), help="comma list, first = reference")
    ap.add_argument("--ipc-ids", default="28,29,30", help="IPC hard ids (1-30; '' for none)")
    ap.add_argument("--sizes", default="1000,2000", help="own sizes ('' for none)")
    ap.add_argument("--seed", type=int, default=10_000, help="own task of n blocks: seed + n")
    ap.add_argument("--validate", action="store_true", help="validate every plan")
    ap.add_argument("--bound", action="store_true", help="expert cost and lower bound per task")
    ap.add_argument("--lb-rounds", type=int, default=0, help="LP bound rounds (0: none)")
    ap.add_argument("--profile", action="store_true", help="cProfile each task's first engine")
    ap.add_argument("--spread", default="", help="decisions of the first task to run spread at")
    ap.add_argument("--out", type=Path, default=None, help="results JSON")
    a = ap.parse_args()

    def ints(s: str) -> list[int]:
        return [int(x) for x in s.split(",") if x.strip()]

    engines = [e for e in a.engines.split(",") if e]
    work = Path(tempfile.mkdtemp(prefix="stack-engines-"))
    rows: list[dict] = []
    tasks = _tasks(ints(a.ipc_ids), ints(a.sizes), a.seed, work)
    if a.spread:
        res = {"model": a.model, "task": tasks[0][0],
               "spread": spread(a.model, read_task(work / "domain.pddl", tasks[0][1]).task,
                                ints(a.spread))}  # fmt: skip
        if a.out is not None:
            a.out.write_text(json.dumps(res) + "\n")
        return
    load = [round(x, 2) for x in os.getloadavg()]
    for name, path in tasks:
        pt = read_task(work / "domain.pddl", path)
        row: dict = {"task": name, "blocks": pt.task.n}
        row["initial_rounds"] = stack_graph(
            load_stack_policy(a.model, engine="numpy").net.cfg, pt.task, pt.task.init,
            GoalArrays(pt.task),
        ).rounds  # fmt: skip
        if a.bound:
            row.update(bounds(pt.task, a.lb_rounds))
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
                           "cost": len(plan), "loop_guard": pol.avoided,
                           "rechecked": pol.rechecked, "overruled": pol.overruled,
                           "recheck_logit_diff": pol.recheck_diff}  # fmt: skip
            if a.bound:
                row[engine]["cost/bound"] = round(len(plan) / max(row["bound"], 1), 4)
                row[engine]["cost/expert"] = round(len(plan) / max(row["expert_cost"], 1), 4)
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
        row["load_after"] = [round(x, 2) for x in os.getloadavg()]
        print(json.dumps(row), flush=True)
        rows.append(row)
        if a.out is not None:  # after every task: a long run keeps what it finished
            a.out.parent.mkdir(parents=True, exist_ok=True)
            res = {"model": a.model, "engines": engines, "seed": a.seed, "load_before": load,
                   "tasks": rows}  # fmt: skip
            a.out.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
