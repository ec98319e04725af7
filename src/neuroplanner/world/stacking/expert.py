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
every plan; the cycles are packed greedily (shortest first), any packing being valid.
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

    def anchors(self, w: int, tower: list[int], height: list[int]) -> list[tuple[int, int]]:
        out = []
        if tower[w] >= 0:
            out.append((tower[w], height[w]))
        g = self.goal[w]
        if g is not None and g >= 0 and tower[g] >= 0:
            out.append((tower[g], height[g]))
        return out

    def shortest_cycle(
        self,
        v: int,
        alive: Sequence[bool],
        tower: list[int],
        height: list[int],
        by_tower: list[list[list[int]]],
        limit: int,
    ) -> list[int] | None:
        """The blocks of a shortest cycle through ``v`` among ``alive`` blocks (length ≤ limit)."""
        va = self.anchors(v, tower, height)
        gv = self.goal[v]
        gpred = gv if gv is not None and gv >= 0 and not self.inpos[gv] else -1

        def is_pred(u: int) -> bool:
            if u == gpred:
                return True
            tu = tower[u]
            return any(tu == t and height[u] > h for t, h in va)

        parent = {v: -1}
        done = [0] * len(by_tower)  # heights below this already expanded, per tower
        frontier = deque([(v, 1)])
        while frontier:
            u, d = frontier.popleft()
            if is_pred(u):
                cyc = [u]
                while parent[cyc[-1]] != -1:
                    cyc.append(parent[cyc[-1]])
                return cyc
            if d >= limit:
                continue
            nxt: list[int] = []
            s = self.support[u]
            if s >= 0 and not self.inpos[u]:
                nxt.append(s)
            t = tower[u]
            if t >= 0:
                h = height[u]
                for hh in range(done[t], h):
                    nxt.extend(by_tower[t][hh])
                done[t] = max(done[t], h)
            for w in nxt:
                if alive[w] and w not in parent:
                    parent[w] = u
                    frontier.append((w, d + 1))
        return None

    def graph(self) -> tuple[list[bool], list[int], list[int], list[list[list[int]]]]:
        tower, height, towers = self.index_towers()
        alive = [not p for p in self.inpos]
        by_tower: list[list[list[int]]] = [[[] for _ in t] for t in towers]
        for w in range(self.n):
            if alive[w]:
                for t, h in self.anchors(w, tower, height):
                    by_tower[t][h].append(w)
        return alive, tower, height, by_tower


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


def _next_move(work: _Work, dead_free: set[int]) -> tuple[int, int] | None:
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
    alive, tower, height, by_tower = work.graph()
    scored = []
    for x in cands:
        dead = x not in dead_free and (
            work.shortest_cycle(x, alive, tower, height, by_tower, work.n + 1) is not None
        )
        if not dead:
            dead_free.add(x)  # the expert's moves only remove edges: x stays deadlock-free
        scored.append((0 if dead else 1, _unlock_depth(work, x), x))
    scored.sort()
    return (scored[0][2], TABLE)


def expert_plan(task: StackTask, state: StackState) -> list[StackAction]:
    """The expert's whole plan from ``state`` (no ``DONE``); one pass, each decision O(towers)
    plus a deadlock check when no constructive move exists."""
    work = _Work(task, state)
    plan: list[StackAction] = []
    dead_free: set[int] = set()
    while True:
        mv = _next_move(work, dead_free)
        if mv is None:
            break
        x, d = mv
        if work.held != x:
            plan.append(work.lift(x))
        plan.append(work.place(x, d))
    return plan


_CACHE: dict[int, tuple[StackTask, StackState, list[StackAction], int]] = {}


def expert_action(task: StackTask, state: StackState) -> StackAction:
    """The expert's action in ``state`` (``DONE`` when solved). Follows a cached plan while the
    states match what it predicted (amortised O(1) per step), replans from scratch otherwise
    (after a failure or a disturbance)."""
    from neuroplanner.world.stacking.state import _apply_unchecked

    if is_goal(task, state):
        return DONE
    key = id(task)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is task and hit[1] == state and hit[3] < len(hit[2]):
        _t, _s, plan, k = hit
    else:
        plan, k = expert_plan(task, state), 0
        if not plan:  # cannot happen for a non-goal state; keep the contract anyway
            return DONE
    act = plan[k]
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = (task, _apply_unchecked(state, act), plan, k + 1)
    return act


def misplaced(task: StackTask, state: StackState) -> list[int]:
    """The blocks not in position (the held block included)."""
    w = _Work(task, state)
    return [i for i in range(task.n) if not w.inpos[i]]


def deadlocks(task: StackTask, state: StackState) -> list[list[int]]:
    """Vertex-disjoint cycles of the precedence graph, packed greedily shortest first."""
    work = _Work(task, state)
    alive, tower, height, by_tower = work.graph()
    out: list[list[int]] = []
    order = [i for i in range(task.n) if alive[i]]
    for limit in (1, 2, 3, 4, task.n + 1):
        for v in order:
            if not alive[v]:
                continue
            cyc = work.shortest_cycle(v, alive, tower, height, by_tower, limit)
            if cyc is not None:
                out.append(cyc)
                for u in cyc:
                    alive[u] = False
    return out


def lower_bound(task: StackTask, state: StackState) -> int:
    """A proven lower bound on the cost of any plan from ``state`` (unit-cost actions): see
    the module docstring for the proof."""
    if is_goal(task, state):
        return 0
    mis = misplaced(task, state)
    h = state.held
    base = 2 * len(mis) - (1 if h is not None else 0)
    return base + 2 * len(deadlocks(task, state))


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
