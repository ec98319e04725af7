"""Which blocks go to the table: a hitting set of the deadlocks, and the bound it proves.

Every plan moves twice (at least) a set ``D`` of misplaced blocks that holds a breaker of
every cycle of the precedence graph (``expert.py``'s docstring), and conversely, with the
normal form of Gupta & Nau (every block moves at most twice, its first of two moves to the
table), any such ``D`` gives a plan of cost ``2 x (misplaced + |D|)`` (less one for a held
block): the expert's constructive moves plus one table move for each block of ``D`` it cannot
place directly. So the optimum is a minimum hitting set of the cycles' breaker sets.

The set the expert uses (:func:`table_set`): start from a packing, hit the known cycles
greedily, then one sweep that searches every breaker for a cycle the set misses and adds one
of its blocks (later additions only shrink what is usable, so one pass ends with a set that
hits every cycle), then drop members whose removal opens no cycle. Optionally an integer
program (``scipy.optimize.milp``, node-limited, deterministic) over the known cycles.

The bound (:func:`strong_lower_bound`): the linear relaxation of the hitting set, over cycles
added by separation (the lightest cycle under the current solution, by Dijkstra, from every
breaker) until none is lighter than 1. Any relaxation over any subset of cycles bounds
``|D|`` from below, so ``base + 2 x ceil(LP)`` is a proven lower bound on the plan cost; on the
IPC tasks it meets the exact optimum where that was computed (``docs/stacking.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from neuroplanner.world.stacking.deadlock import _Graph, _Work, base_bound, deadlocks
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


def strong_lower_bound(task: StackTask, state: StackState, rounds: int = 60) -> int:
    """The hitting-set bound ``base_bound + 2 x ceil(LP)``, the LP being the fractional
    hitting set of the cycles found by :func:`lp_bound` (never below
    :func:`expert.lower_bound`: the packing's cycles are among them)."""
    if is_goal(task, state):
        return 0
    value, _rounds = lp_bound(task, state, rounds)
    return base_bound(task, state) + 2 * math.ceil(value - 1e-6)


def lightest_cycle(
    graph: _Graph, v: int, weight: list[float], below: float = 1.0
) -> tuple[float, list[int]] | None:
    """The cycle that ``v`` breaks with the least total ``weight`` on its breakers (Dijkstra
    on the layered graph; a tower's edges are one event, scanned once), if that weight is
    under ``below``; its weight and breakers."""
    import heapq

    work, tower, height, by_tower = graph.work, graph.tower, graph.height, graph.by_tower
    if tower[v] < 0:
        return None
    done = [0] * len(by_tower)
    final: dict[tuple[int, int], tuple[Any, bool]] = {}
    heap: list[tuple[float, int, int, Any, Any]] = []
    seq = 0

    def push(d: float, kind: int, payload: Any, parent: Any) -> None:
        nonlocal seq
        if d < below - 1e-9:
            seq += 1
            heapq.heappush(heap, (d, seq, kind, payload, parent))

    start = (v, -1)
    push(weight[v], 1, (tower[v], height[v]), (start, True))
    while heap:
        d, _s, kind, payload, parent = heapq.heappop(heap)
        if kind == 1:  # a tower event: every anchor below that height, at distance d
            t, h = payload
            for hh in range(done[t], h):
                for wl in by_tower[t][hh]:
                    if wl not in final:
                        push(d, 0, wl, (parent[0], True))
            done[t] = max(done[t], h)
            continue
        node = payload
        if node in final or (node[1] == 1 and (node[0], 0) in final):
            continue
        final[node] = parent
        u, lay = node
        if node == (v, 1):
            breakers = [v]
            cur = node
            while True:
                src, via_tower = final[cur]
                if src == start:
                    return d, breakers
                if src[1] == 1 and via_tower:
                    breakers.append(src[0])
                cur = src
        if tower[u] >= 0:
            push(d + (weight[u] if lay == 1 else 0.0), 1, (tower[u], height[u]), (node, True))
        s = work.support[u]
        if s >= 0 and not work.inpos[s]:
            push(d, 0, (s, 1), (node, False))
    return None


def lp_bound(task: StackTask, state: StackState, rounds: int = 60) -> tuple[float, int]:
    """The fractional hitting-set bound over *all* cycles, by separation: solve the linear
    program over the known cycles, add every cycle lighter than 1 under its solution, repeat
    until none is. Over any set of cycles the program is a relaxation of the hitting set, so
    its value bounds ``|D|`` from below for every plan; at convergence it is the fractional
    optimum over all cycles. Returns the value and the rounds used (``rounds`` + 1: stopped
    before convergence, the bound still valid)."""
    import numpy as np
    from scipy.optimize import linprog
    from scipy.sparse import csr_matrix

    work = _Work(task, state)
    graph = work.graph()
    every = [not p for p in work.inpos]
    breakers = [v for v in range(task.n) if every[v] and graph.breaker_cycle(v, every)]
    cycles = {frozenset(c) for c in deadlocks(task, state)}
    if not breakers:
        return 0.0, 0
    for r in range(rounds):
        rows = list(cycles)
        if rows:
            ri = [k for k, c in enumerate(rows) for _ in c]
            ci = [u for c in rows for u in c]
            a = csr_matrix((-np.ones(len(ri)), (ri, ci)), shape=(len(rows), task.n))
            res = linprog(
                np.ones(task.n), A_ub=a, b_ub=-np.ones(len(rows)), bounds=(0, 1), method="highs"
            )
            x = [float(v) for v in res.x]
            value = float(res.fun)
        else:
            x, value = [0.0] * task.n, 0.0
        new = 0
        for v in breakers:
            hit = lightest_cycle(graph, v, x)
            if hit is not None:
                c = frozenset(hit[1])
                if c not in cycles:
                    cycles.add(c)
                    new += 1
        if not new:
            return value, r + 1
    return value, rounds + 1


def breakers_of(task: StackTask, state: StackState) -> list[int]:
    """The clear misplaced blocks off the table whose move to the table breaks a deadlock
    (there may be a constructive move too: that is for the caller to weigh)."""
    work = _Work(task, state)
    graph = work.graph()
    every = [not p for p in work.inpos]
    return [
        x
        for x in sorted(work.tops)
        if every[x] and work.below[x] >= 0 and graph.breaker_cycle(x, every) is not None
    ]


def cycle_hits(task: StackTask, state: StackState) -> list[int]:
    """Per block, on how many distinct cycles it is a breaker, the cycles being the shortest
    one that each breaker breaks (``deadlocks``' packing added): a count of how much of the
    state's deadlock structure moving that block to the table removes."""
    work = _Work(task, state)
    graph = work.graph()
    every = [not p for p in work.inpos]
    cycles = {frozenset(c) for c in deadlocks(task, state)}
    for v in range(task.n):
        if every[v]:
            cyc = graph.breaker_cycle(v, every)
            if cyc is not None:
                cycles.add(frozenset(cyc))
    count = [0] * task.n
    for c in cycles:
        for u in c:
            count[u] += 1
    return count
