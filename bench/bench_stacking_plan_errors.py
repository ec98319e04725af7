"""Where a learned blocksworld planner's plans lose against the expert, on the IPC 2023 tasks.

    PYTHONPATH=src OMP_NUM_THREADS=1 nice -n 10 python bench/bench_stacking_plan_errors.py \\
        --model blocksworld --sets medium --ids 1,10,20,30 --out /tmp/errors.json

Runs the model (``StackPolicy``, loop guard on) and the expert on the same IPC test tasks and
classifies every *move* (a lift and the place that follows it) of the model's plan by the
state it was made in:

* ``constructive``: the block ends in position (never has to move again);
* ``lifted in position``: it moved a block that was in position;
* ``off-goal, own goal free``: a constructive move of this very block existed (its goal
  spot was free) and it went elsewhere;
* ``non-constructive, constructive existed``: another block had a constructive move;
* ``deadlock break, in the hitting set`` / ``... not in the hitting set``: no constructive
  move existed, the block lies on a deadlock (breaks a cycle of the precedence graph) and
  goes to the table; whether the expert's hitting set (``hitting.table_set`` of that state)
  holds it;
* ``to the table, no deadlock``: no constructive move existed, the block breaks no cycle;
* ``onto a wrong block``: no constructive move existed and it was stacked where it is not
  in position.

Also the expert's own count of non-constructive moves, blocks moved twice or more, the loop
guard's uses; with ``--mode ranks`` how often each breaker-ranking label rule
(``StackTrainConfig.breaker_rank``) changes a training label; and with ``--mode dist`` the
task distributions (towers, misplaced, the share of blocks the hitting set sends through the
table) of the IPC generator against the training generator. Cost ratios use the LP lower
bound (``hitting.strong_lower_bound``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.baselines.stacking import policy_plan
from neuroplanner.world.stacking import ipc2023 as ipc
from neuroplanner.world.stacking.deadlock import _Work
from neuroplanner.world.stacking.expert import expert_plan
from neuroplanner.world.stacking.hitting import strong_lower_bound, table_set
from neuroplanner.world.stacking.pddl_io import read_task
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    _apply_unchecked,
)

KINDS = (
    "constructive",
    "lifted in position",
    "off-goal, own goal free",
    "non-constructive, constructive existed",
    "deadlock break, in the hitting set",
    "deadlock break, not in the hitting set",
    "to the table, no deadlock",
    "onto a wrong block",
)


def ipc_tasks(sets: list[str], ids: list[int] | None, work: Path) -> list[tuple[str, StackTask]]:
    """The IPC test tasks named, regenerated (byte-identical) and read back."""
    chosen = tuple(s for s in ipc.TEST_SETS if s.folder.split("/")[1] in sets)
    ipc.write_tasks(work, chosen)
    out = []
    for s in chosen:
        for k, _b, _seed in s.sizes():
            if ids and k not in ids:
                continue
            name = ipc.task_name(s.folder, k)
            out.append((name, read_task(work / "domain.pddl", work / name).task))
    return out


def classify(task: StackTask, plan: list[StackAction], hitting: bool = True) -> Counter[str]:
    """Every move of ``plan`` (from ``task.init``) by the kinds above."""
    s = task.init
    kinds: Counter[str] = Counter()
    i = 0
    while i < len(plan):
        lift, place = plan[i], plan[i + 1] if i + 1 < len(plan) else None
        if lift.op not in (Op.PICKUP, Op.UNSTACK) or place is None:
            kinds["other"] += 1  # a plan that starts holding, or ends holding
            s = _apply_unchecked(s, lift)
            i += 1
            continue
        work = _Work(task, s)
        x = lift.block
        d = TABLE if place.op == Op.PUTDOWN else place.dest
        cons = [y for y in work.tops if not work.inpos[y] and work.dest(y) is not None]
        own = work.dest(x) if not work.inpos[x] else None
        was_in = work.inpos[x]
        work.lift(x)
        work.place(x, d)
        if was_in:
            k = "lifted in position"
        elif work.inpos[x]:
            k = "constructive"
        elif own is not None:
            k = "off-goal, own goal free"
        elif cons:
            k = "non-constructive, constructive existed"
        elif d != TABLE:
            k = "onto a wrong block"
        else:
            w0 = _Work(task, s)
            every = [not p for p in w0.inpos]
            if w0.graph().breaker_cycle(x, every) is None:
                k = "to the table, no deadlock"
            elif not hitting or x in table_set(task, s).blocks:
                k = "deadlock break, in the hitting set"
            else:
                k = "deadlock break, not in the hitting set"
        kinds[k] += 1
        s = _apply_unchecked(_apply_unchecked(s, lift), place)
        i += 2
    return kinds


def moved_counts(task: StackTask, plan: list[StackAction]) -> dict[str, int]:
    per = Counter(a.block for a in plan if a.op in (Op.PICKUP, Op.UNSTACK))
    return {
        "moved": len(per),
        "moved_twice_or_more": sum(1 for v in per.values() if v >= 2),
        "moved_3_or_more": sum(1 for v in per.values() if v >= 3),
    }


def errors(
    model: str, sets: list[str], ids: list[int] | None, hitting: bool, costs_only: bool = False
) -> dict[str, Any]:
    from neuroplanner.online.stacking import load_stack_policy

    pol = load_stack_policy(model)
    rows = []
    tot: dict[str, Counter[str]] = {"model": Counter(), "expert": Counter()}
    with tempfile.TemporaryDirectory() as tmp:
        for name, task in ipc_tasks(sets, ids, Path(tmp)):
            t0 = time.perf_counter()
            plan = policy_plan(pol, task)
            secs = time.perf_counter() - t0
            ex = expert_plan(task, task.init)
            lb = strong_lower_bound(task, task.init)
            if costs_only:
                km, ke = Counter[str](), Counter[str]()
            else:
                km, ke = classify(task, plan, hitting), classify(task, ex, hitting)
            tot["model"].update(km)
            tot["expert"].update(ke)
            row = {
                "task": name,
                "blocks": task.n,
                "cost": len(plan),
                "expert": len(ex),
                "lb": lb,
                "seconds": round(secs, 2),
                "loop_guard": pol.avoided,
                "model_moves": dict(km),
                "expert_moves": dict(ke),
                "model_blocks": moved_counts(task, plan),
                "expert_blocks": moved_counts(task, ex),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    cost = sum(r["cost"] for r in rows)
    exc = sum(r["expert"] for r in rows)
    lb = sum(r["lb"] for r in rows)
    summary = {
        "tasks": len(rows),
        "cost": cost,
        "expert": exc,
        "lb": lb,
        "cost_over_lb": round(cost / lb, 4),
        "expert_over_lb": round(exc / lb, 4),
        "loop_guard": sum(r["loop_guard"] for r in rows),
        "model_moves": {k: tot["model"][k] for k in KINDS if tot["model"][k]},
        "expert_moves": {k: tot["expert"][k] for k in KINDS if tot["expert"][k]},
    }
    print(json.dumps(summary), flush=True)
    return {"model": model, "rows": rows, "summary": summary}


def _stats(task: StackTask, state: StackState) -> dict[str, float]:
    work = _Work(task, state)
    mis = sum(1 for i in range(task.n) if not work.inpos[i])
    towers = sum(1 for b in state.below if b == TABLE)
    gtowers = sum(1 for g in task.goal if g == TABLE)
    twice = len(table_set(task, state).blocks) if mis else 0
    return {
        "n": task.n,
        "towers": towers,
        "goal_towers": gtowers,
        "misplaced": mis / task.n,
        "twice": twice / task.n,
        "held": float(any(b == HELD for b in state.below)),
    }


def dist(samples: int, seed: int) -> dict[str, Any]:
    """Mean task statistics: the IPC test sets, the IPC generator's procedure at 2..30 blocks
    (numpy draws, tower break 0.1) and the training draw of ``training.stacking``."""
    from neuroplanner.training.stacking import StackTrainConfig, _draw_task
    from neuroplanner.world.stacking.generate import random_task

    def mean(rows: list[dict[str, float]]) -> dict[str, float]:
        return {k: round(float(np.mean([r[k] for r in rows])), 3) for k in rows[0]}

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for s in ("easy", "medium", "hard"):
            ts = ipc_tasks([s], None, Path(tmp) / s)
            out[f"ipc {s}"] = mean([_stats(t, t.init) for _n, t in ts])
    rng = np.random.default_rng(seed)
    ipc_like = [
        random_task(int(rng.integers(2, 31)), rng, p_new=0.1, held=False) for _ in range(samples)
    ]
    out["ipc procedure, 2-30 blocks"] = mean([_stats(t, t.init) for t in ipc_like])
    cfg = StackTrainConfig()
    drawn = [_draw_task(cfg, rng) for _ in range(samples)]
    out["training draw (StackTrainConfig())"] = mean([_stats(t, t.init) for t in drawn])
    for k, v in out.items():
        print(k, v, flush=True)
    return out


def label_check(model: str, episodes: int, seed: int) -> dict[str, Any]:
    """On the model's own closed-loop trajectories at 15..30 blocks (half the tasks by the IPC
    procedure, half by :func:`random_task`), the expert's one-step cost-to-go ``q(a) = 1 +
    len(expert_plan(apply(s, a)))`` of every action: how often the model's choice is no
    tie-positive (``q > len(expert_plan(s))``, the training label) or not the argmin of ``q``,
    and how often the cached expert's own action (``expert_action``, the label's ``a*``)
    is not the argmin."""
    from neuroplanner.online.stacking import load_stack_policy
    from neuroplanner.world.stacking.expert import expert_action
    from neuroplanner.world.stacking.generate import random_task
    from neuroplanner.world.stacking.state import applicable_actions, apply, is_goal

    pol = load_stack_policy(model)
    rng = np.random.default_rng(seed)
    c: Counter[str] = Counter()
    for ep in range(episodes):
        n = int(rng.integers(15, 31))
        task = random_task(n, rng, p_new=0.1, held=False) if ep % 2 == 0 else random_task(n, rng)
        pol.reset(task)
        s, k = task.init, 0
        while not is_goal(task, s) and k < 8 * n:
            a = pol.act(s)
            acts = [x for x in applicable_actions(s) if x.op != Op.DONE]
            base = len(expert_plan(task, s))
            q = [1 + len(expert_plan(task, apply(s, x))) for x in acts]
            c["states"] += 1
            c["model not tie-positive"] += q[acts.index(a)] > base
            c["model not argmin"] += q[acts.index(a)] > min(q)
            c["model regret vs argmin"] += q[acts.index(a)] - min(q)
            c["expert_action not argmin"] += q[acts.index(expert_action(task, s))] > min(q)
            c["argmin below the expert's plan"] += min(q) < base
            s = apply(s, a)
            k += 1
    out = dict(c)
    print(json.dumps(out), flush=True)
    return {"model": model, "episodes": episodes, "seed": seed, **out}


def rank_check(samples: int, seed: int) -> dict[str, Any]:
    """How often each ``StackTrainConfig.breaker_rank`` rule changes a training label: the
    states of ``samples`` expert episodes of the default training draw, labelled with every
    rule; the hand-empty states with two or more tied breakers, and per rule the states
    whose positives differ from the plain tie labels."""
    from dataclasses import replace

    from neuroplanner.training.stacking import (
        BREAKER_RANKS,
        StackTrainConfig,
        _draw_task,
        _episode_states,
        label,
    )
    from neuroplanner.world.stacking.expert import expert_action
    from neuroplanner.world.stacking.hitting import breakers_of
    from neuroplanner.world.stacking.state import applicable_actions

    base = StackTrainConfig(breaker_rank="")  # the plain tie labels
    rng = np.random.default_rng(seed)
    runs = [
        (t, _episode_states(base, t, rng, expert_action))
        for t in (_draw_task(base, rng) for _ in range(samples))
    ]
    states = [(t, s) for t, ss in runs for s in ss]
    plain = [label(base, base.model, t, s, 0).pos for t, s in states]
    tied = 0
    for (t, s), pos in zip(states, plain, strict=True):
        if s.held is None:
            br = set(breakers_of(t, s))
            acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
            tied += sum(1 for i, a in enumerate(acts) if pos[i] and a.block in br) >= 2
    out: dict[str, Any] = {
        "episodes": samples,
        "seed": seed,
        "decisions": len(states),
        "states with 2+ tied breakers": tied,
    }
    for how in BREAKER_RANKS[1:]:
        cfg = replace(base, breaker_rank=how)
        out[f"changed by {how}"] = sum(
            bool((label(cfg, cfg.model, t, s, 0).pos != p).any())
            for (t, s), p in zip(states, plain, strict=True)
        )
    print(json.dumps(out), flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("errors", "dist", "labels", "ranks"), default="errors")
    ap.add_argument("--model", default="blocksworld")
    ap.add_argument("--sets", default="medium", help="comma list of easy,medium,hard")
    ap.add_argument("--ids", default="", help="comma list of instance ids (default all)")
    ap.add_argument("--no-hitting", action="store_true", help="skip the hitting-set split")
    ap.add_argument("--costs-only", action="store_true", help="plan costs, no move classes")
    ap.add_argument("--samples", type=int, default=400, help="tasks per distribution / episodes")
    ap.add_argument("--seed", type=int, default=20_000)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    ids = [int(x) for x in a.ids.split(",") if x.strip()] or None
    if a.mode == "dist":
        res = dist(a.samples, a.seed)
    elif a.mode == "ranks":
        res = rank_check(a.samples, a.seed)
    elif a.mode == "labels":
        res = label_check(a.model, a.samples, a.seed)
    else:
        res = errors(a.model, a.sets.split(","), ids, not a.no_hitting, a.costs_only)
    if a.out is not None:
        a.out.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
