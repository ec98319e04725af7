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

from neuroplanner.world.stacking.deadlock import (  # noqa: F401 - re-exported
    _Graph,
    _Work,
    base_bound,
    deadlocks,
    lower_bound,
    misplaced,
)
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


def unlock_depth(task: StackTask, state: StackState, top: int) -> int:
    """How many blocks, from the clear ``top`` down, must go to the table before a
    constructive move opens under them (``10**9`` if clearing that tower never gives one):
    the expert's order among deadlock breakers."""
    return _unlock_depth(_Work(task, state), top)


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
