"""The stacking expert and lower bounds against the exact optimum on small tasks (A* with the
packing bound as its admissible heuristic), and US / GN1 beside it.

    PYTHONPATH=src nice -n 10 python bench/bench_stacking_expert.py --sizes 3,4,5,6,7 --tasks 30
"""

from __future__ import annotations

import argparse
import heapq

import numpy as np

from neuroplanner.world.stacking.expert import expert_plan, lower_bound, us_plan
from neuroplanner.world.stacking.generate import random_task
from neuroplanner.world.stacking.hitting import strong_lower_bound
from neuroplanner.world.stacking.state import (
    StackState,
    StackTask,
    applicable_actions,
    apply,
    is_goal,
)


def optimal(task: StackTask) -> int:
    """A* with :func:`lower_bound` (admissible: a proven bound)."""
    s0 = task.init
    heap = [(lower_bound(task, s0), 0, s0.below)]
    g = {s0.below: 0}
    while heap:
        _f, gc, b = heapq.heappop(heap)
        if g.get(b, 1 << 30) < gc:
            continue
        s = StackState(b)
        if is_goal(task, s):
            return gc
        for a in applicable_actions(s):
            v = apply(s, a)
            if gc + 1 < g.get(v.below, 1 << 30):
                g[v.below] = gc + 1
                heapq.heappush(heap, (gc + 1 + lower_bound(task, v), gc + 1, v.below))
    raise AssertionError("unreachable goal")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3,4,5,6,7")
    ap.add_argument("--tasks", type=int, default=30)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--partial", type=float, default=0.0, help="drop each goal relation w.p.")
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    print("| n | tasks | expert/opt | gn1/opt | us/opt | packing lb/opt | LP lb/opt | bad |")
    print("|---|---|---|---|---|---|---|---|")
    for n in (int(x) for x in a.sizes.split(",")):
        r = []
        bad = 0
        for _ in range(a.tasks):
            t = random_task(n, rng, partial=a.partial)
            o = optimal(t)
            e, g = len(expert_plan(t, t.init)), len(expert_plan(t, t.init, table=False))
            u, lb, lp = (
                len(us_plan(t, t.init)),
                lower_bound(t, t.init),
                strong_lower_bound(t, t.init),
            )
            bad += not (lb <= lp <= o <= min(e, g, u))
            if o:
                r.append((e / o, g / o, u / o, lb / o, lp / o))
        m = np.mean(r, axis=0)
        print(f"| {n} | {a.tasks} | " + " | ".join(f"{x:.4f}" for x in m) + f" | {bad} |")


if __name__ == "__main__":
    main()
