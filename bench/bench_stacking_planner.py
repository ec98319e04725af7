"""The learned blocksworld planner: latency, plan cost, failures, the done scan, tall towers.

    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/bench_stacking_planner.py \\
        --model blocksworld --parts latency,quality,failures,scan,towers --out out/stack-bench

Every task is drawn by :func:`neuroplanner.world.stacking.generate.random_task` at seeds from
``--seed`` (default 10,000; training draws from its own seed 0 stream and ≤ 30 blocks), so the
sizes above 30 were never trained on. Parts:

* ``latency``: ms per decision in closed loop from the task's start, by size (wall clock and
  process CPU; ``--engine`` picks how the rounds run).
* ``quality``: closed-loop plan cost (no failures) against the expert's plan and the proven
  lower bound (:func:`~neuroplanner.world.stacking.expert.lower_bound`), by size.
* ``failures``: success and steps under pick/place failures ``p`` and disturbances ``q``,
  the network and the expert on the same episode seeds.
* ``scan``: random legal states (a random task's goal, a random state, half of them holding a
  block); counts the unsolved ones where the network alone would say done (its done logit at
  least its best action's, numpy's logits on a C engine's near tie, as the planner decides) —
  the policy's shield replaces those, this counts the network. Batched on the C engines
  (:mod:`neuroplanner.online.stacking_scan`); ``--scan-states 1000000,1000000,20000`` is the
  issue's 10⁶ at 10 and 100 blocks.
* ``towers``: one tower of N blocks under a goal that is the same tower with one more block
  ``z`` on top; in ``ok`` the tower stands right (the expert picks up ``z``), in ``swapped``
  its two bottom blocks are swapped, so every block is misplaced and the right move is to
  unstack the top — the two states differ only N blocks down. Also the tower alone under its
  own goal: done when right, not done when swapped. Run with the model's own rounds
  (``L + extra``) and with fixed round counts, to show which depth the decision needs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from neuroplanner.networks.atoms_stacking import stack_graph
from neuroplanner.online import stacking_scan
from neuroplanner.online.stacking import ENGINES, StackPolicy, load_stack_policy
from neuroplanner.training.stacking_tasks import step_with_failures, tower_probe
from neuroplanner.world.stacking.expert import expert_action, expert_plan, lower_bound
from neuroplanner.world.stacking.generate import random_task
from neuroplanner.world.stacking.state import (
    Op,
    StackAction,
    StackTask,
    is_goal,
)


def _rollout(
    pol: StackPolicy | None, task: StackTask, p: float, q: float, seed: int, cap: int
) -> tuple[bool, int]:
    rng = np.random.default_rng(seed)
    if pol is not None:
        pol.reset(task)
    s, k = task.init, 0
    while k < cap and not is_goal(task, s):
        a = expert_action(task, s) if pol is None else pol.act(s)
        if a.op == Op.DONE:
            break
        s = step_with_failures(s, a, p, q, rng)
        k += 1
    return is_goal(task, s), k


def latency(pol: StackPolicy, sizes: list[int], decisions: int, seed: int) -> list[dict]:
    out = []
    for n in sizes:
        task = random_task(n, np.random.default_rng(seed + n))
        pol.reset(task)
        s, rounds = task.init, []
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(decisions):
            rounds.append(stack_graph(pol.net.cfg, task, s, pol.goal).rounds)
            a = pol.act(s)
            if a.op == Op.DONE:
                break
            s = step_with_failures(s, a, 0.0, 0.0, np.random.default_rng(0))
        dt = (time.perf_counter() - t0) / len(rounds)
        dc = (time.process_time() - c0) / len(rounds)
        row = {"n": n, "decisions": len(rounds), "ms_per_decision": round(1e3 * dt, 2),
               "cpu_ms_per_decision": round(1e3 * dc, 2),
               "mean_rounds": round(float(np.mean(rounds)), 1)}  # fmt: skip
        print(row, flush=True)
        out.append(row)
    return out


def warm(model: str, sizes: list[int], tol: float, decisions: int, seed: int) -> list[dict]:
    """The warm-started fixed-point shortcut against the definition (rounds from zeros) on the
    same closed-loop states: how often the decisions differ, rounds and time per decision."""
    out = []
    fast, cold = load_stack_policy(model, warm=tol), load_stack_policy(model, engine="numpy")
    for n in sizes:
        task = random_task(n, np.random.default_rng(seed + n))
        fast.reset(task)
        cold.reset(task)
        s, differ, k, t_fast, t_cold = task.init, 0, 0, 0.0, 0.0
        while k < decisions and not is_goal(task, s):
            t0 = time.perf_counter()
            a = fast.act(s)
            t1 = time.perf_counter()
            b = cold.act(s)
            t_fast += t1 - t0
            t_cold += time.perf_counter() - t1
            differ += a != b
            s = step_with_failures(s, a, 0.0, 0.0, np.random.default_rng(0))
            k += 1
        row = {"n": n, "tol": tol, "decisions": k, "differ": differ,
               "warm_rounds_per_decision": round(fast.rounds_run / max(k, 1), 1),
               "cold_rounds_per_decision": round(cold.rounds_run / max(k, 1), 1),
               "warm_ms": round(1e3 * t_fast / max(k, 1), 2),
               "cold_ms": round(1e3 * t_cold / max(k, 1), 2)}  # fmt: skip
        print(row, flush=True)
        out.append(row)
    return out


def quality(pol: StackPolicy, sizes: list[int], episodes: int, seed: int) -> list[dict]:
    out = []
    for n in sizes:
        cost = exp = lb = solved = avoided = 0
        t0 = time.perf_counter()
        for ep in range(episodes):
            task = random_task(n, np.random.default_rng(seed + 1000 * n + ep))
            ok, k = _rollout(pol, task, 0.0, 0.0, 0, 4 * n + 20)
            avoided += pol.avoided
            solved += ok
            cost += k
            exp += len(expert_plan(task, task.init))
            lb += lower_bound(task, task.init)
        row = {"n": n, "episodes": episodes, "solved": solved, "cost": cost, "expert": exp,
               "lower_bound": lb, "loop_guard": avoided,
               "cost/expert": round(cost / max(exp, 1), 4),
               "cost/lb": round(cost / max(lb, 1), 4),
               "seconds_per_task": round((time.perf_counter() - t0) / episodes, 2)}  # fmt: skip
        print(row, flush=True)
        out.append(row)
    return out


def failures(pol: StackPolicy, sizes: list[int], episodes: int, seed: int, q: float) -> list[dict]:
    out = []
    for p in (0.2, 0.45):
        for n in sizes:
            net_ok = exp_ok = net_steps = exp_steps = avoided = 0
            for ep in range(episodes):
                task = random_task(n, np.random.default_rng(seed + 7 * n + ep))
                cap = 40 * n + 100
                ok, k = _rollout(pol, task, p, q, seed + ep, cap)
                avoided += pol.avoided
                eok, ek = _rollout(None, task, p, q, seed + ep, cap)
                net_ok += ok
                exp_ok += eok
                net_steps += k
                exp_steps += ek
            row = {"p": p, "q": q, "n": n, "episodes": episodes, "success": net_ok / episodes,
                   "expert_success": exp_ok / episodes, "steps": net_steps,
                   "expert_steps": exp_steps, "loop_guard": avoided,
                   "steps/expert": round(net_steps / max(exp_steps, 1), 4)}  # fmt: skip
            print(row, flush=True)
            out.append(row)
    return out


def scan(pol: StackPolicy, sizes: list[int], states: int, seed: int) -> list[dict]:
    """The done scan (:func:`neuroplanner.online.stacking_scan.scan`: batched on the C
    engines, the planner's own decision per state)."""
    out = []
    for n in sizes:
        row = stacking_scan.scan(pol, n, states, seed)
        print(row, flush=True)
        out.append(row)
    return out


def _say(a: StackAction) -> str:
    return "done" if a.op == Op.DONE else f"{a.op.name.lower()} {a.block}"


def towers(pol: StackPolicy, sizes: list[int], fixed: list[int]) -> list[dict]:
    out = []
    for n in sizes:
        for case, (task, want) in tower_probe(n).items():
            for rounds in [None, *fixed]:
                pol.reset(task)
                acts, lg, done = pol.scores(task.init, rounds)
                got = "done" if done >= lg.max() else _say(acts[int(np.argmax(lg))])
                r = stack_graph(pol.net.cfg, task, task.init, pol.goal).rounds
                row = {"n": n, "case": case, "rounds": r if rounds is None else rounds,
                       "own_rounds": rounds is None, "want": want, "got": got,
                       "right": got == want}  # fmt: skip
                print(row, flush=True)
                out.append(row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="blocksworld")
    ap.add_argument("--parts", default="latency,quality,failures,scan,towers")
    ap.add_argument("--name", default="stacking-planner", help="the JSON file's name")
    ap.add_argument("--seed", type=int, default=10_000)
    ap.add_argument("--latency-sizes", default="10,100,488,1000")
    ap.add_argument("--decisions", type=int, default=30)
    ap.add_argument("--quality-sizes", default="10,30,60,100,200")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--failure-sizes", default="10,30,60")
    ap.add_argument("--q", type=float, default=0.05)
    ap.add_argument("--scan-sizes", default="10,100,488")
    ap.add_argument("--scan-states", default="10000,1000,100")
    ap.add_argument("--tower-sizes", default="30,100,488")
    ap.add_argument("--fixed-rounds", default="8,32")
    ap.add_argument("--warm", type=float, default=None, help="run with StackPolicy.warm = TOL")
    ap.add_argument(
        "--engine", default=None, choices=ENGINES, help="how the rounds run (default: the fastest)"
    )
    ap.add_argument("--warm-sizes", default="100,488")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()

    def ints(s: str) -> list[int]:
        return [int(x) for x in s.split(",") if x]

    pol = load_stack_policy(a.model, warm=a.warm, engine=a.engine)
    parts = a.parts.split(",")
    res: dict = {"model": a.model, "seed": a.seed, "warm": a.warm, "engine": pol.engine}
    if "warm" in parts:
        res["warm_vs_cold"] = warm(a.model, ints(a.warm_sizes), a.warm or 1e-3, a.decisions, a.seed)
    if "latency" in parts:
        res["latency"] = latency(pol, ints(a.latency_sizes), a.decisions, a.seed)
    if "quality" in parts:
        res["quality"] = quality(pol, ints(a.quality_sizes), a.episodes, a.seed)
    if "failures" in parts:
        res["failures"] = failures(pol, ints(a.failure_sizes), a.episodes, a.seed, a.q)
    if "scan" in parts:
        res["scan"] = [
            r
            for n, k in zip(ints(a.scan_sizes), ints(a.scan_states), strict=True)
            for r in scan(pol, [n], k, a.seed)
        ]
    if "towers" in parts:
        res["towers"] = towers(pol, ints(a.tower_sizes), ints(a.fixed_rounds))
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / f"{a.name}.json").write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
