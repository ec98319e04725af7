"""A near-optimal stacking expert from any state, and a proven lower bound on the plan cost.

Words (Gupta & Nau 1992; Slaney & Thiébaux, "Blocks World revisited", AIJ 125, 2001):

* A block is **in position** when it and every block under it stand where the goal allows:
  for each block ``k`` of that chain, the goal puts ``k`` on what it stands on (or says nothing
  of ``k``), and the goal puts no *other* block on (and keeps clear) what ``k`` stands on. A
  held block is never in position. A block in position never has to move; every **misplaced**
  block must move at least once (if ``k`` never moved, nothing under it could move either, and
  the wrong relation in its chain would stay).
* A **constructive move** puts a clear misplaced block where it ends up in position: on the
  table if the goal puts it there (or says nothing of it), on its goal block when that block is
  in position and clear.
* The **precedence graph** on misplaced blocks: ``a -> x`` when ``a`` stands above ``x`` or
  above ``x``'s goal block (``a`` must leave before ``x``'s last move), and ``y -> x`` when
  the goal puts ``x`` on the misplaced ``y`` (``y``'s last move comes before ``x``'s). Every
  edge orders the first (or last) move of its tail before the last move of its head, so in a
  plan where every block of a cycle moves once, the cycle would order a move before itself:
  **every cycle (a deadlock) holds a block that moves at least twice.**

The expert (GN1 with a choice): make a constructive move when there is one; otherwise move to
the table a clear block that lies on a deadlock, the one whose move frees a constructive move
soonest (fewest blocks above the first spot where clearing helps), falling back to the
shallowest such clear block when none is deadlocked. It never moves a block in position, so
from any state it finishes within ``2 x misplaced`` moves (each block at most twice).

:func:`lower_bound` (proof): each action moves exactly one block; a non-held misplaced block
moves at least once (2 actions: lift, place), the held one at least once when the state is no
goal (1 action: place). A set of vertex-disjoint cycles of the precedence graph holds that
many distinct blocks moved at least twice, each second move costing 2 more actions. So
``2 x misplaced-on-the-table-or-towers + [held] + 2 x disjoint cycles`` is a lower bound on
every plan (plus 2 when the held block cannot go to its goal at once: the first action must put
it somewhere else, so it moves twice; it lies on no cycle as a breaker, so this is disjoint
from them); the cycles are packed greedily (shortest first), any packing being valid.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from neuroplanner.world.stacking.state import (
    DONE,
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    _apply_unchecked,
    is_goal,
)


class _Work:
    """Mutable arrays of one state under one goal: moves keep ``inpos`` exact in O(1)."""

    def __init__(self, task: StackTask, state: StackState) -> None:
        n = task.n
        self.n = n
        self.goal = task.goal
        self.support = task.support_of
        self.below = list(state.below)
        self.above = list(state.above)
        self.held = state.held
        self.inpos = [False] * n
        for t in state.towers():
            ok = True
            for k in t:
                ok = ok and self._rel_ok(k, self.below[k])
                self.inpos[k] = ok
        self.tops = {i for i in range(n) if self.above[i] < 0 and self.below[i] != HELD}

    def _rel_ok(self, k: int, c: int) -> bool:
        g = self.goal[k]
        if g is not None and g != c:
            return False
        return c == TABLE or self.support[c] in (-1, k)

    def dest(self, x: int) -> int | None:
        """Where a constructive move takes the clear or held misplaced ``x`` now, or ``None``."""
        g = self.goal[x]
        if g is None or g == TABLE:
            return TABLE if self.below[x] != TABLE else None
        if self.inpos[g] and self.above[g] < 0 and self.below[g] != HELD:
            return g
        return None

    def lift(self, x: int) -> StackAction:
        b = self.below[x]
        act = StackAction(Op.PICKUP, x) if b == TABLE else StackAction(Op.UNSTACK, x, b)
        if b >= 0:
            self.above[b] = -1
            self.tops.add(b)
        self.below[x] = HELD
        self.held = x
        self.tops.discard(x)
        self.inpos[x] = False
        return act

    def place(self, x: int, d: int) -> StackAction:
        act = StackAction(Op.PUTDOWN, x) if d == TABLE else StackAction(Op.STACK, x, d)
        self.below[x] = d
        if d >= 0:
            self.above[d] = x
            self.tops.discard(d)
        self.tops.add(x)
        self.held = None
        self.inpos[x] = self._rel_ok(x, d) and (d == TABLE or self.inpos[d])
        return act

    # the precedence graph, implicit: tails of x are the blocks above x's anchors
    def index_towers(self) -> tuple[list[int], list[int], list[list[int]]]:
        tower = [-1] * self.n
        height = [-1] * self.n
        towers: list[list[int]] = []
        for i in range(self.n):
            if self.below[i] == TABLE:
                t = [i]
                while self.above[t[-1]] >= 0:
                    t.append(self.above[t[-1]])
                for h, k in enumerate(t):
                    tower[k], height[k] = len(towers), h
                towers.append(t)
        return tower, height, towers

    def graph(self) -> _Graph:
        """The precedence graph of the current state (see the module docstring)."""
        tower, height, towers = self.index_towers()
        by_tower: list[list[list[tuple[int, int]]]] = [[[] for _ in t] for t in towers]
        for w in range(self.n):
            if self.inpos[w]:
                continue
            if tower[w] >= 0:  # blocks above w: their first move precedes w's first move
                by_tower[tower[w]][height[w]].append((w, _FIRST))
            g = self.goal[w]
            if g is not None and g >= 0 and tower[g] >= 0:  # ... above w's goal: w's last move
                by_tower[tower[g]][height[g]].append((w, _LAST))
        return _Graph(self, tower, height, by_tower)


_START, _FIRST, _LAST = -1, 0, 1


class _Graph:
    """The precedence graph, implicit: an edge enters ``first(w)`` from every block above
    ``w`` and ``last(w)`` from every block above ``w``'s goal block and from that goal block
    when misplaced. Moving ``u`` twice splits it into ``first(u) -> last(u)``; a cycle is
    broken only by splitting a block it enters at ``last`` and leaves from ``first`` (a
    *breaker*)."""

    def __init__(
        self,
        work: _Work,
        tower: list[int],
        height: list[int],
        by_tower: list[list[list[tuple[int, int]]]],
    ) -> None:
        self.work, self.tower, self.height, self.by_tower = work, tower, height, by_tower

    def breaker_cycle(
        self, v: int, usable: Sequence[bool], limit: int = 1 << 30
    ) -> list[int] | None:
        """The breakers of a shortest cycle that ``v`` breaks, using only ``usable`` blocks as
        breakers (other blocks may lie on it as non-breakers); ``None`` if there is none."""
        work, tower, height, by_tower = self.work, self.tower, self.height, self.by_tower
        if tower[v] < 0 or not usable[v]:
            return None
        parent: dict[tuple[int, int], tuple[int, int, bool]] = {}
        done = [0] * len(by_tower)
        frontier: deque[tuple[int, int, int]] = deque()
        target = (v, _LAST)

        def expand(u: int, lay: int, d: int) -> tuple[int, int] | None:
            nxt: list[tuple[tuple[int, int], bool]] = []
            t = tower[u]
            if t >= 0 and (lay != _LAST or usable[u]):
                for hh in range(done[t], height[u]):
                    nxt.extend((wl, True) for wl in by_tower[t][hh])
                done[t] = max(done[t], height[u])
            s = work.support[u]
            if s >= 0 and not work.inpos[s]:
                nxt.append(((s, _LAST), False))
            for wl, via_tower in nxt:
                if wl != target and (
                    wl in parent or (wl[1] == _LAST and (wl[0], _FIRST) in parent)
                ):
                    continue
                parent[wl] = (u, lay, via_tower)
                if wl == target:
                    return wl
                frontier.append((wl[0], wl[1], d + 1))
            return None

        hit = expand(v, _START, 1)
        while hit is None and frontier:
            u, lay, d = frontier.popleft()
            if d < limit:
                hit = expand(u, lay, d)
        if hit is None:
            return None
        breakers = []
        node = hit
        while True:
            u, lay, via_tower = parent[node]
            if lay == _START:
                breakers.append(v)
                return breakers
            if lay == _LAST and via_tower:
                breakers.append(u)
            node = (u, lay)


_FAR = 10**9


def _unlock_depth(work: _Work, top: int) -> int:
    """How many blocks, from ``top`` down, must go to the table before the block under them,
    once clear, gives a constructive move (``_FAR`` if clearing this tower never helps)."""
    removed: set[int] = set()
    x = top
    while True:
        b = work.below[x]
        if b < 0:
            return _FAR
        removed.add(x)
        if work.inpos[b]:
            s = work.support[b]
            free = s in removed or (s >= 0 and work.above[s] < 0 and work.below[s] != HELD)
            if s >= 0 and not work.inpos[s] and free:
                return len(removed)
            return _FAR
        g = work.goal[b]
        if g is None or g == TABLE:
            return len(removed)
        if work.inpos[g] and work.above[g] < 0 and work.below[g] != HELD:
            return len(removed)
        x = b


def _next_move(
    work: _Work, dead_free: set[int], prefer: frozenset[int] = frozenset()
) -> tuple[int, int] | None:
    """(block, destination) of the expert's next move, or ``None`` in a goal arrangement."""
    if work.held is not None:
        d = work.dest(work.held)
        return (work.held, TABLE if d is None else d)
    cands = []
    for x in sorted(work.tops):
        if not work.inpos[x]:
            d = work.dest(x)
            if d is not None:
                return (x, d)
            if work.below[x] != TABLE:
                cands.append(x)
    if not cands:
        return None
    # no constructive move: break a deadlock, the one that frees a constructive move soonest
    graph = work.graph()
    every = [True] * work.n
    ranked = sorted((x not in prefer, _unlock_depth(work, x), x) for x in cands)
    for _pref, _depth, x in ranked:
        if x in dead_free:
            continue
        if graph.breaker_cycle(x, every) is not None:
            return (x, TABLE)
        dead_free.add(x)  # the expert's moves only remove edges: x stays deadlock-free
    return (ranked[0][2], TABLE)  # unreachable when the theory holds; keep a legal move


class StackExpert:
    """The expert as a stateful policy over one task: it keeps its working arrays between
    calls, so a step that goes as predicted costs one decision (O(towers)); any other state
    (a failure, a disturbance) rebuilds them in O(n). With ``table=True`` the blocks to move
    through the table come from :func:`hitting.table_set` (a hitting set of the deadlocks),
    else from the GN1 rule alone."""

    def __init__(self, task: StackTask, state: StackState | None = None, table: bool = True):
        self.task = task
        start = task.init if state is None else state
        self.prefer: frozenset[int] = frozenset()
        if table:
            from neuroplanner.world.stacking.hitting import table_set

            self.prefer = table_set(task, start).blocks
        self._sync(start)

    def _sync(self, state: StackState) -> None:
        self.work = _Work(self.task, state)
        self.dead_free: set[int] = set()

    def action(self, state: StackState) -> StackAction:
        """The next action in ``state`` (``DONE`` in a goal state)."""
        work = self.work
        if state.below != tuple(work.below):
            self._sync(state)
            work = self.work
        mv = _next_move(work, self.dead_free, self.prefer)
        if mv is None:
            return DONE
        x, d = mv
        return work.place(x, d) if work.held == x else work.lift(x)


def expert_plan(task: StackTask, state: StackState, table: bool = True) -> list[StackAction]:
    """The expert's whole plan from ``state`` (no ``DONE``)."""
    ex = StackExpert(task, state, table)
    plan: list[StackAction] = []
    s = state
    while True:
        act = ex.action(s)
        if act.op is Op.DONE:
            return plan
        plan.append(act)
        s = _apply_unchecked(s, act)


_CACHE: dict[int, StackExpert] = {}


def expert_action(task: StackTask, state: StackState) -> StackAction:
    """The expert's action in ``state`` (``DONE`` when solved), near-optimal from any state.
    Keeps one :class:`StackExpert` per task (amortised O(towers) per step along its plan)."""
    if is_goal(task, state):
        return DONE
    ex = _CACHE.get(id(task))
    if ex is None or ex.task is not task:
        if len(_CACHE) > 16:
            _CACHE.clear()
        ex = _CACHE[id(task)] = StackExpert(task, state)
    return ex.action(state)


def misplaced(task: StackTask, state: StackState) -> list[int]:
    """The blocks not in position (the held block included)."""
    w = _Work(task, state)
    return [i for i in range(task.n) if not w.inpos[i]]


def deadlocks(task: StackTask, state: StackState) -> list[list[int]]:
    """Cycles of the precedence graph with pairwise disjoint sets of breakers (each list is
    one cycle's breakers), packed greedily shortest first."""
    work = _Work(task, state)
    graph = work.graph()
    usable = [not p for p in work.inpos]
    out: list[list[int]] = []
    order = [i for i in range(task.n) if usable[i]]
    for limit in (1, 2, 3, 4, 6, task.n + 2):
        for v in order:
            cyc = graph.breaker_cycle(v, usable, limit)
            if cyc is not None:
                out.append(cyc)
                for u in cyc:
                    usable[u] = False
    return out


def lower_bound(task: StackTask, state: StackState) -> int:
    """A proven lower bound on the cost of any plan from ``state`` (unit-cost actions): see
    the module docstring for the proof."""
    if is_goal(task, state):
        return 0
    return base_bound(task, state) + 2 * len(deadlocks(task, state))


def base_bound(task: StackTask, state: StackState) -> int:
    """``2 x misplaced``, less one for a held block (its first move is one action), plus two
    when that block cannot go to its goal now (it must then move twice)."""
    work = _Work(task, state)
    base = 2 * sum(1 for p in work.inpos if not p)
    h = state.held
    if h is not None:
        base += -1 + (2 if work.dest(h) is None else 0)
    return base


def us_plan(task: StackTask, state: StackState) -> list[StackAction]:
    """The plain greedy (US): a constructive move if any, else the first misplaced clear block
    off the table to the table. A baseline for the expert."""
    work = _Work(task, state)
    plan: list[StackAction] = []
    while True:
        if work.held is not None:
            x = work.held
            d = work.dest(x)
            plan.append(work.place(x, TABLE if d is None else d))
            continue
        mv = None
        spare = None
        for x in sorted(work.tops):
            if not work.inpos[x]:
                d = work.dest(x)
                if d is not None:
                    mv = (x, d)
                    break
                if spare is None and work.below[x] != TABLE:
                    spare = x
        if mv is None and spare is not None:
            mv = (spare, TABLE)
        if mv is None:
            return plan
        plan.append(work.lift(mv[0]))
        plan.append(work.place(*mv))
