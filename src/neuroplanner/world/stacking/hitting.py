"""Which blocks go to the table: a hitting set of the deadlocks, and the bound it proves.

Every plan moves twice (at least) a set ``D`` of misplaced blocks that holds a breaker of
every cycle of the precedence graph (``expert.py``'s docstring), and conversely, with the
normal form of Gupta & Nau (every block moves at most twice, its first of two moves to the
table), any such ``D`` gives a plan of cost ``2 x (misplaced + |D|)`` (less one for a held
block): the expert's constructive moves plus one table move for each block of ``D`` it cannot
place directly. So the optimum is a minimum hitting set of the cycles' breaker sets.

Cycles are generated lazily (implicit hitting set): start from a packing, hit the known
cycles greedily, search for a cycle that the current set misses, add it, repeat until the set
hits every cycle (checked by a search from every block). Then an integer program over the
known cycles (``scipy.optimize.milp``, HiGHS, node-limited so the answer is deterministic)
may find a smaller set; its dual bound, over any subset of the cycles, is a lower bound on
``|D|`` for every plan, so ``2 x misplaced (- 1 if held) + 2 x ceil(dual bound)`` is a proven
lower bound on the plan cost, exact when the program closes its gap on a set that hits all
cycles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from neuroplanner.world.stacking.expert import _Graph, _Work, base_bound, deadlocks
from neuroplanner.world.stacking.state import StackState, StackTask, is_goal


@dataclass(frozen=True)
class TableSet:
    """A hitting set ``blocks`` of the known cycles, whether it hits every cycle (``valid``),
    and a lower bound on the size of any hitting set (``bound``)."""

    blocks: frozenset[int]
    valid: bool
    bound: int
    cycles: int


def _greedy(cycles: list[frozenset[int]]) -> set[int]:
    left = list(range(len(cycles)))
    chosen: set[int] = set()
    while left:
        count: dict[int, int] = {}
        for c in left:
            for u in cycles[c]:
                count[u] = count.get(u, 0) + 1
        best = min(count, key=lambda u: (-count[u], u))
        chosen.add(best)
        left = [c for c in left if best not in cycles[c]]
    return chosen


def _unhit(
    graph: _Graph, work: _Work, chosen: set[int], breakers: list[int]
) -> list[frozenset[int]]:
    """Cycles missed by ``chosen``, one search per breaker (empty: ``chosen`` hits all)."""
    usable = [not work.inpos[i] and i not in chosen for i in range(work.n)]
    found = []
    for v in breakers:
        if usable[v]:
            cyc = graph.breaker_cycle(v, usable)
            if cyc is not None:
                found.append(frozenset(cyc))
    return found


def _sweep(
    graph: _Graph, work: _Work, chosen: set[int], breakers: list[int], cycles: list[frozenset[int]]
) -> set[int]:
    """Extend ``chosen`` until it hits every cycle: each breaker is searched until it breaks
    no cycle the set misses (later additions only shrink what is usable, so one pass is
    enough), then members whose removal opens no cycle are dropped."""
    usable = [not work.inpos[i] and i not in chosen for i in range(work.n)]
    count: dict[int, int] = {}
    for c in cycles:
        for u in c:
            count[u] = count.get(u, 0) + 1
    for v in breakers:
        while usable[v]:
            cyc = graph.breaker_cycle(v, usable)
            if cyc is None:
                break
            c = frozenset(cyc)
            cycles.append(c)
            for u in c:
                count[u] = count.get(u, 0) + 1
            pick = max(c, key=lambda u: (count[u], -u))
            chosen.add(pick)
            usable[pick] = False
    for d in sorted(chosen, key=lambda u: (count.get(u, 0), u)):
        usable[d] = True
        if graph.breaker_cycle(d, usable) is None:
            chosen.discard(d)
        else:
            usable[d] = False
    return chosen


def _milp(cycles: list[frozenset[int]], n: int, node_limit: int) -> tuple[set[int] | None, float]:
    """The program's best hitting set (``None`` if it found none) and its dual bound."""
    try:
        import numpy as np
        from scipy.optimize import Bounds, LinearConstraint, milp
        from scipy.sparse import csr_matrix
    except ImportError:  # scipy absent: no program, the packing bound stands
        return None, 0.0
    used = sorted({u for c in cycles for u in c})
    col = {u: k for k, u in enumerate(used)}
    rows = [r for r, c in enumerate(cycles) for _ in c]
    cols = [col[u] for c in cycles for u in c]
    a = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(cycles), len(used)))
    res = milp(
        np.ones(len(used)),
        constraints=LinearConstraint(a, lb=1),
        integrality=np.ones(len(used)),
        bounds=Bounds(0, 1),
        options={"node_limit": node_limit, "presolve": True},
    )
    bound = float(getattr(res, "mip_dual_bound", 0.0) or 0.0)
    if res.x is None:
        return None, bound
    return {used[k] for k in range(len(used)) if res.x[k] > 0.5}, bound


def table_set(
    task: StackTask, state: StackState, programs: int = 0, node_limit: int = 500
) -> TableSet:
    """A small set of blocks to move through the table that hits every cycle, and a bound on
    any such set. ``programs`` > 0 runs up to that many integer programs over the known
    cycles, keeping a smaller set when it hits every cycle (the lower bound needs them)."""
    work = _Work(task, state)
    graph = work.graph()
    every = [not p for p in work.inpos]
    breakers = [v for v in range(task.n) if every[v] and graph.breaker_cycle(v, every)]
    cycles = [frozenset(c) for c in deadlocks(task, state)]
    bound = float(len(cycles))
    chosen = _sweep(graph, work, _greedy(cycles), breakers, cycles)
    for _ in range(programs if cycles else 0):
        best, dual = _milp(list(set(cycles)), task.n, node_limit)
        bound = max(bound, dual)
        if best is None or len(best) >= len(chosen):
            break
        missed = _unhit(graph, work, best, breakers)
        if not missed:
            chosen = best
            break
        cycles += missed
    return TableSet(frozenset(chosen), True, math.ceil(bound - 1e-6), len(cycles))


def strong_lower_bound(task: StackTask, state: StackState, programs: int = 4) -> int:
    """The hitting-set bound: ``2 x misplaced (- 1 if held) + 2 x (bound on |D|)``; never
    below :func:`expert.lower_bound`, and exact when the program closes its gap."""
    if is_goal(task, state):
        return 0
    return base_bound(task, state) + 2 * table_set(task, state, programs=programs).bound
