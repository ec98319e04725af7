"""The precedence graph of a stacking state under its goal, its deadlocks, and the packing
lower bound: what the expert (:mod:`.expert`) and the hitting-set bound (:mod:`.hitting`) both
build on. Words and the bound's proof: the docstring of :mod:`.expert`."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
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
