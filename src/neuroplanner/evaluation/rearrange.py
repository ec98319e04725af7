"""Closed-loop evaluation of rearrangement planners: thousands of episodes at once, in numpy.

Every planner (a learned one, the optimal expert, a classical replanner) runs through
:func:`run_condition` on the same seeded tasks. The world is held as arrays over episodes
(cube cells, the gripper, an occupancy grid), so the big conditions (128 cubes on 32x32,
1,000 episodes) cost seconds, not hours.

Same draws for every planner. Whether an attempt fails, and where a failed place drops its
cube, is a pure function of (episode seed, attempt index); whether a disturbance happens at a
step, which cube it moves and where, of (episode seed, step). Two planners that take equally
good actions therefore meet the same failures, and ``steps_over_expert`` compares each planner
with the expert on the same episodes and draws. ``steps_over_optimal`` is the exact version of
the same question: the steps an optimal planner needs along *this* planner's trajectory (the
optimal cost from the start, plus what each failure and disturbance it met added), so it is
1.0 exactly when every successful primitive moved the optimal cost-to-go down by one.

A cell is stored as its index ``x * G + y``; a held cube's cell is -1. Primitive kinds are the
values of :class:`~neuroplanner.world.domain.Primitive` (Pick 0, Place 1, Done 2).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.online.policy import BatchPolicy, Policy
from neuroplanner.world.domain import (
    DONE,
    Action,
    Domain,
    Pos,
    Primitive,
    State,
    Task,
    pick,
    place,
    random_swap_task,
)
from neuroplanner.world.rearrange import random_task, step_budget
from neuroplanner.world.rearrange_env import ExpertPolicy as ExpertStep

PICK, PLACE, STOP = int(Primitive.PICK), int(Primitive.PLACE), int(Primitive.DONE)
EVAL_SEED = 7_000_000  # episode e of a condition is seeded EVAL_SEED + e: far from training seeds


# --- batched tasks, states and actions -------------------------------------------------------
@dataclass(frozen=True)
class TaskBatch:
    """``E`` tasks of ``N`` cubes on one ``grid``: start and goal cells (E, N), buffers (E,)."""

    grid: int
    start: np.ndarray
    goal: np.ndarray
    buffer: np.ndarray
    seeds: np.ndarray

    @property
    def episodes(self) -> int:
        return len(self.goal)

    @property
    def n_cubes(self) -> int:
        return int(self.goal.shape[1])

    @property
    def domain(self) -> Domain:
        return Domain(self.grid)

    def task(self, e: int) -> Task:
        """Episode ``e`` as a plain :class:`Task` (the buffer is its ``temp``)."""
        g = self.grid
        return Task(
            start=tuple(cell_pos(c, g) for c in self.start[e]),
            goal=tuple(cell_pos(c, g) for c in self.goal[e]),
            temp=cell_pos(self.buffer[e], g),
        )

    def take(self, rows: np.ndarray) -> TaskBatch:
        return TaskBatch(
            self.grid, self.start[rows], self.goal[rows], self.buffer[rows], self.seeds[rows]
        )


@dataclass
class StateBatch:
    """Cube cells (E, N), -1 while held, and the held cube (E,), -1 for an empty hand."""

    pos: np.ndarray
    held: np.ndarray

    def state(self, e: int, grid: int) -> State:
        h = int(self.held[e])
        return State(
            tuple(None if c < 0 else cell_pos(c, grid) for c in self.pos[e]), h if h >= 0 else None
        )

    def take(self, rows: np.ndarray) -> StateBatch:
        return StateBatch(self.pos[rows].copy(), self.held[rows].copy())


@dataclass(frozen=True)
class ActionBatch:
    """One action per row: ``kind`` (Primitive value), ``cube`` for Pick, ``cell`` for Place."""

    kind: np.ndarray
    cube: np.ndarray
    cell: np.ndarray

    @staticmethod
    def of(actions: Sequence[Action], grid: int) -> ActionBatch:
        kind = np.array([int(a.kind) for a in actions], dtype=np.int64)
        cube = np.array([-1 if a.cube is None else a.cube for a in actions], dtype=np.int64)
        cell = np.array([pos_cell(a.target, grid) for a in actions], dtype=np.int64)
        return ActionBatch(kind, cube, cell)

    def action(self, b: int, grid: int) -> Action:
        k = int(self.kind[b])
        if k == PICK:
            return pick(int(self.cube[b]))
        if k == PLACE:
            return place(*cell_pos(int(self.cell[b]), grid))
        return DONE


def cell_pos(c: int, grid: int) -> Pos:
    return (float(int(c) // grid), float(int(c) % grid))


def pos_cell(p: Pos | None, grid: int) -> int:
    """The cell index of ``p``; -1 for no target or a point off the grid."""
    if p is None:
        return -1
    x, y = p
    if not (float(x).is_integer() and float(y).is_integer() and 0 <= x < grid and 0 <= y < grid):
        return -1
    return int(x) * grid + int(y)


def occupancy(pos: np.ndarray, cells: int) -> np.ndarray:
    """(E, cells) grid of which cube stands where, -1 for a free cell."""
    e, n = pos.shape
    occ = np.full((e, cells), -1, dtype=np.int16)  # at most 4096 cells on a 64x64 grid
    rr, cc = np.nonzero(pos >= 0)
    occ[rr, pos[rr, cc]] = cc
    return occ


# --- tasks for a condition -------------------------------------------------------------------
def make_tasks(
    n_cubes: int, grid: int, episodes: int, seed: int, kind: str = "rearrange"
) -> TaskBatch:
    """Episode ``e`` is :func:`random_task` (or the thesis's swap) drawn with seed ``seed + e``,
    so any other harness that seeds the same way meets the same tasks."""
    dom = Domain(grid)
    if kind not in ("rearrange", "swap"):
        raise NeuroplannerError(f"unknown task kind {kind!r}: use rearrange or swap")
    if kind == "swap" and n_cubes != 2:
        raise NeuroplannerError("the swap task has exactly 2 cubes")
    seeds = seed + np.arange(episodes, dtype=np.int64)
    start = np.empty((episodes, n_cubes), np.int64)
    goal = np.empty((episodes, n_cubes), np.int64)
    buffer = np.empty(episodes, np.int64)
    for e, s in enumerate(seeds):
        rng = np.random.default_rng(int(s))
        t = random_swap_task(dom, rng) if kind == "swap" else random_task(dom, n_cubes, rng)
        start[e] = [pos_cell(p, grid) for p in t.start]
        goal[e] = [pos_cell(p, grid) for p in t.goal]
        buffer[e] = pos_cell(t.temp, grid)
    return TaskBatch(grid, start, goal, buffer, seeds)


def tasks_from(tasks: Sequence[Task], grid: int, seeds: np.ndarray | None = None) -> TaskBatch:
    """A :class:`TaskBatch` from plain tasks (all with the same number of cubes)."""
    start = np.array([[pos_cell(p, grid) for p in t.start] for t in tasks], np.int64)
    goal = np.array([[pos_cell(p, grid) for p in t.goal] for t in tasks], np.int64)
    buffer = np.array([pos_cell(t.temp, grid) for t in tasks], np.int64)
    seeds = np.arange(len(tasks), dtype=np.int64) if seeds is None else seeds
    return TaskBatch(grid, start, goal, buffer, seeds)


# --- the optimal expert's reasoning, batched (held equal to world.rearrange by tests) --------
@dataclass(frozen=True)
class BatchStructure:
    """world.rearrange.structure over rows: which cubes are misplaced, who blocks whose goal,
    chain heads, cycle members and the number of cycles (see :func:`chain_heads`)."""

    misplaced: np.ndarray  # (E, N) bool
    blocker: np.ndarray  # (E, N) the cube on i's goal, -1 if free or i is home
    heads: np.ndarray  # (E, N) bool: misplaced, on the table, goal free
    in_cycle: np.ndarray  # (E, N) bool
    n_cycles: np.ndarray  # (E,)


def _rows(orow: np.ndarray | None, e: int) -> np.ndarray:
    return np.arange(e) if orow is None else np.asarray(orow)


def batch_structure(
    goal: np.ndarray, pos: np.ndarray, occ: np.ndarray, orow: np.ndarray | None = None
) -> BatchStructure:
    """Chains and cycles by pointer doubling: each cube points at the cube on its goal.

    ``occ`` is an occupancy grid; row ``i`` of ``goal``/``pos`` is row ``orow[i]`` of it (all
    rows in order by default), so the loop never copies the big grid. A cell is the goal of one
    cube at most, so every cube is pointed at by at most one other: the pointer graph is
    disjoint paths and cycles. Only unresolved nodes are doubled, and doubling stops as soon
    as one round resolves no path node and changes no cycle's running minimum: then every
    path end is found (a path holds nodes at every distance below its longest) and every
    cycle is covered.
    """
    e, n = goal.shape
    m = n + 1  # node n of each row is the sentinel "end of path"; nodes are flat indices
    r = _rows(orow, e)
    misplaced = pos != goal
    cells = occ.shape[1]
    blocker = np.where(misplaced, occ.ravel()[r[:, None] * cells + goal], -1).astype(np.int64)
    heads = misplaced & (blocker < 0) & (pos >= 0)
    off = (np.arange(e) * m)[:, None]
    nxt = np.empty((e, m), np.int64)
    nxt[:, :n] = np.where(blocker >= 0, blocker, n) + off
    nxt[:, n] = off[:, 0] + n
    nxt = nxt.ravel()
    low = np.arange(e * m)  # running minimum of the flat indices ahead (same row: same order)
    pend = np.flatnonzero(np.pad(blocker >= 0, ((0, 0), (0, 1))).ravel())
    cyc = np.empty(0, np.int64)
    while len(pend):
        j = nxt[pend]
        new_low, new_nxt = np.minimum(low[pend], low[j]), nxt[j]
        moved = bool((new_low != low[pend]).any())
        low[pend], nxt[pend] = new_low, new_nxt
        resolved = new_nxt % m == n
        if not resolved.any() and not moved:
            cyc = pend
            break
        pend = pend[~resolved]
    in_cycle = np.zeros(e * m, bool)
    in_cycle[cyc] = True
    n_cycles = np.bincount(cyc[low[cyc] == cyc] // m, minlength=e)
    return BatchStructure(misplaced, blocker, heads, in_cycle.reshape(e, m)[:, :n], n_cycles)


def chain_heads(s: BatchStructure, cubes: np.ndarray) -> np.ndarray:
    """The head of each row's ``cubes[row]`` chain (the cube itself when its goal is free, or
    when it is a cycle member: a cycle has no head): follow goal blockers to a free goal."""
    r = np.arange(len(cubes))
    cur = cubes.copy()
    nxt = s.blocker[r, cur]
    go = np.flatnonzero((nxt >= 0) & ~s.in_cycle[r, cur])
    while len(go):
        cur[go] = nxt[go]
        nxt[go] = s.blocker[go, cur[go]]
        go = go[nxt[go] >= 0]
    return cur


def _rows_of(s: BatchStructure, rows: np.ndarray) -> BatchStructure:
    return BatchStructure(
        s.misplaced[rows], s.blocker[rows], s.heads[rows], s.in_cycle[rows], s.n_cycles[rows]
    )


def structure_cost(s: BatchStructure, pos: np.ndarray, held: np.ndarray) -> np.ndarray:
    """world.rearrange.optimal_cost from a structure: 2 (misplaced on the table + cycles), plus
    1 for a held cube that can go home, 3 for one that must be parked and re-picked."""
    cost = 2 * ((s.misplaced & (pos >= 0)).sum(1) + s.n_cycles)
    h = np.maximum(held, 0)
    blocked = s.blocker[np.arange(len(held)), h] >= 0
    return cost + np.where(held >= 0, np.where(blocked, 3, 1), 0)


def batch_optimal_cost(
    goal: np.ndarray,
    pos: np.ndarray,
    held: np.ndarray,
    occ: np.ndarray,
    orow: np.ndarray | None = None,
) -> np.ndarray:
    """world.rearrange.optimal_cost per row: primitives to the goal without failures, no Done."""
    return structure_cost(batch_structure(goal, pos, occ, orow), pos, held)


def expert_batch(
    tasks: TaskBatch, states: StateBatch, occ: np.ndarray | None = None
) -> ActionBatch:
    """world.rearrange.expert_action per row: chain heads before cycles, lowest index first;
    a held cube goes home if it can, else to the first parking cell (buffer first)."""
    goal, pos, held = tasks.goal, states.pos, states.held
    e = len(goal)
    occ = occupancy(pos, tasks.grid**2) if occ is None else occ
    s = batch_structure(goal, pos, occ)
    kind = np.full(e, STOP, np.int64)
    cube = np.full(e, -1, np.int64)
    cell = np.full(e, -1, np.int64)
    empty = held < 0
    any_head, any_cyc = s.heads.any(1), s.in_cycle.any(1)
    pick_rows = empty & (any_head | any_cyc)
    first = np.where(any_head, s.heads.argmax(1), s.in_cycle.argmax(1))
    kind[pick_rows], cube[pick_rows] = PICK, first[pick_rows]
    hr = np.flatnonzero(~empty)
    if len(hr):
        kind[hr] = PLACE
        cell[hr] = _expert_place(tasks.take(hr), held[hr], occ[hr], s, hr)
    return ActionBatch(kind, cube, cell)


def _expert_place(
    tasks: TaskBatch, held: np.ndarray, occ: np.ndarray, s: BatchStructure, srow: np.ndarray
) -> np.ndarray:
    """Home if free; else the buffer if free; else the first free cell that is no goal and not
    the buffer (row-major); else the first free goal, in cube order, other than the head's."""
    e = len(held)
    r = np.arange(e)
    home = tasks.goal[r, held]
    out = home.copy()
    blocked = occ[r, home] >= 0
    buf_free = occ[r, tasks.buffer] < 0
    out[blocked & buf_free] = tasks.buffer[blocked & buf_free]
    rest = np.flatnonzero(blocked & ~buf_free)
    if len(rest):
        plain = occ[rest] < 0
        plain[np.arange(len(rest))[:, None], tasks.goal[rest]] = False
        plain[np.arange(len(rest)), tasks.buffer[rest]] = False
        ok = plain.any(1)
        out[rest[ok]] = plain[ok].argmax(1)
        for i in np.flatnonzero(~ok):  # crowded tables only: free goals other than the head's
            row = rest[i]
            head = int(chain_heads(_rows_of(s, srow[row : row + 1]), held[row : row + 1])[0])
            for j, g in enumerate(tasks.goal[row]):
                if j != head and occ[row, g] < 0:
                    out[row] = g
                    break
    return out


def optimal_mask(
    tasks: TaskBatch,
    states: StateBatch,
    acts: ActionBatch,
    occ: np.ndarray,
    orow: np.ndarray | None = None,
    s: BatchStructure | None = None,
) -> np.ndarray:
    """world.rearrange.is_optimal per row (inapplicable actions are never optimal)."""
    goal, pos, held = tasks.goal, states.pos, states.held
    e, n = goal.shape
    s = batch_structure(goal, pos, occ, orow) if s is None else s
    r, o = np.arange(e), _rows(orow, e)
    empty = held < 0
    c = np.clip(acts.cube, 0, n - 1)
    good_pick = (
        (acts.kind == PICK)
        & empty
        & (acts.cube >= 0)
        & (acts.cube < n)
        & (s.heads | s.in_cycle)[r, c]
    )
    good_done = (acts.kind == STOP) & empty & ~s.misplaced.any(1)
    h = np.maximum(held, 0)
    t = np.clip(acts.cell, 0, occ.shape[1] - 1)
    free_t = (acts.cell >= 0) & (acts.cell < occ.shape[1]) & (occ[o, t] < 0)
    home = goal[r, h]
    home_free = occ[o, home] < 0
    head_goal = goal[r, chain_heads(s, h)]
    good_place = (
        (acts.kind == PLACE) & ~empty & free_t & np.where(home_free, t == home, t != head_goal)
    )
    return good_pick | good_done | good_place


# --- policies --------------------------------------------------------------------------------
RearrangePolicy = BatchPolicy[TaskBatch, StateBatch, ActionBatch]
"""What the harness drives (the batched face of :mod:`neuroplanner.online.policy`): the task
specifications at ``reset_batch`` only, then ``act_batch(states, rows)`` with the current states
of episodes ``rows`` (indices into the reset batch). Nothing that the world derives from the
goal is passed after reset."""
StepPolicy = Policy[Task, State, Action]
"""A per-episode planner (the scalar face of the contract): ``reset(task)``, ``act(state)``."""


class ExpertPolicy:
    """The optimal expert, vectorised: world.rearrange.expert_action for every row at once."""

    name = "expert"

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        return expert_batch(self.tasks.take(rows), states)


class RowPolicy:
    """Drives one per-episode planner per row (the scalar expert, a replanner, any planner with
    ``reset(task)`` / ``act(observation)``); ``make()`` builds a fresh one for each episode."""

    def __init__(self, name: str, make: Callable[[Domain], StepPolicy]) -> None:
        self.name, self._make = name, make
        self._rows: list[StepPolicy] = []

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks
        self._rows = []
        for e in range(tasks.episodes):
            pol = self._make(tasks.domain)
            pol.reset(tasks.task(e))
            self._rows.append(pol)

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        g = self.tasks.grid
        acts = [self._rows[int(r)].act(states.state(i, g)) for i, r in enumerate(rows)]
        return ActionBatch.of(acts, g)


class GreedyPolicy:
    """A deliberately weak planner that never parks: it moves a cube whose goal is free and
    says Done when none is (so it gives up on every cycle). A yardstick for the harness."""

    name = "greedy-no-park"

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        t = self.tasks.take(rows)
        occ = occupancy(states.pos, t.grid**2)
        s = batch_structure(t.goal, states.pos, occ)
        e = len(rows)
        kind = np.full(e, STOP, np.int64)
        cube = np.full(e, -1, np.int64)
        cell = np.full(e, -1, np.int64)
        empty = states.held < 0
        pr = empty & s.heads.any(1)
        kind[pr], cube[pr] = PICK, s.heads.argmax(1)[pr]
        hr = ~empty
        kind[hr] = PLACE
        cell[hr] = t.goal[np.flatnonzero(hr), states.held[hr]]
        return ActionBatch(kind, cube, cell)


class PlannerPolicy:
    """A learned rearrangement planner (online.rearrange.RearrangePlanner) in the harness.

    The relational design decides through its signature table
    (:class:`~neuroplanner.networks.relational_table.SignatureTable`, the same decisions as
    the planner's ``decide_cells`` at a fraction of the cost; ``table=False`` uses
    ``decide_cells`` itself). Other designs use the planner's stateless
    ``act_batch(tasks, states)``. The planner's domain is set to each condition's grid.
    """

    def __init__(self, planner: Any, name: str, table: bool = True) -> None:
        self.planner, self.name, self.use_table = planner, name, table
        self._table: Any = None
        self._table_of: Any = None

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks
        self.planner.domain = tasks.domain
        self.cells = getattr(self.planner, "fast", None) is not None and hasattr(
            self.planner, "decide_cells"
        )
        self.table = None
        if self.cells and self.use_table:
            from neuroplanner.networks.relational_table import SignatureTable, goal_owner

            if self._table_of is not self.planner.fast:
                self._table, self._table_of = SignatureTable(self.planner.fast), self.planner.fast
            self.table = self._table
            self.owner = goal_owner(tasks.goal, tasks.grid)

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        t = self.tasks.take(rows)
        if self.table is not None:
            return _table_decide(self.table, t, states, self.owner[rows])
        if self.cells:
            kind, cube, cell = self.planner.decide_cells(t.goal, t.buffer, states.pos, states.held)
            return ActionBatch(np.asarray(kind), np.asarray(cube), np.asarray(cell))
        g = t.grid
        tasks = [t.task(i) for i in range(len(rows))]
        acts = self.planner.act_batch(tasks, [states.state(i, g) for i in range(len(rows))])
        return ActionBatch.of(acts, g)

    def bound(self, domain: Domain) -> StepPolicy:
        """The planner's batch-1 API on ``domain`` (``reset(task)``, ``act(state)``)."""
        return _Bound(self.planner, domain)


def _table_decide(table: Any, t: TaskBatch, states: StateBatch, owner: np.ndarray) -> ActionBatch:
    """The planner's decisions through its signature table (networks.relational_table), with
    the argmax of ``RearrangePlanner.decide_cells``."""
    from neuroplanner.networks.relational import first_best
    from neuroplanner.online.crowded import crowded_place

    n = t.n_cubes
    logits, cand = table.grid_logits(states.pos, states.held, t.goal, t.buffer, t.grid, owner)
    best = first_best(logits)
    kind = np.where(best < n, PICK, PLACE)
    kind[best == n] = STOP
    cube = np.where(best < n, best, -1)
    c = np.take_along_axis(cand, np.clip(best - n - 1, 0, None)[:, None], 1)[:, 0]
    cell = np.where(best > n, c, -1)
    crowd = crowded_place(t.goal, t.buffer, states.pos, states.held, cand, t.grid, cell)
    on = crowd >= 0
    kind[on], cube[on], cell[on] = PLACE, -1, crowd[on]
    return ActionBatch(kind, cube, cell)


class _Bound:
    """A planner's batch-1 API with its domain set at every reset."""

    def __init__(self, planner: Any, domain: Domain) -> None:
        self.planner, self.domain = planner, domain
        self.name = str(getattr(planner, "name", "planner"))

    def reset(self, task: Task) -> None:
        self.planner.reset(task, self.domain)

    def act(self, observation: State) -> Action:
        return self.planner.act(observation)


# --- the draws: pure functions of (episode seed, index) --------------------------------------
_FAIL, _DROP, _DIST, _DIST_CUBE, _DIST_CELL = range(5)
_M = np.uint64(0xFFFFFFFFFFFFFFFF)


def _mix(z: np.ndarray) -> np.ndarray:
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def uniform(seeds: np.ndarray, index: np.ndarray, stream: int) -> np.ndarray:
    """A uniform [0, 1) number per row that depends only on (seed, index, stream) (splitmix64)."""
    with np.errstate(over="ignore"):
        z = _mix(np.asarray(seeds, np.int64).astype(np.uint64) + np.uint64(stream << 56))
        z = _mix(z ^ np.asarray(index, np.int64).astype(np.uint64))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


def _kth_true(mask: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Per row, the index of the ``floor(u * count)``-th True entry of ``mask`` (E, M)."""
    count = mask.sum(1)
    k = np.minimum((u * count).astype(np.int64), np.maximum(count - 1, 0))
    csum = np.cumsum(mask, 1)
    return (csum > k[:, None]).argmax(1)


# --- the closed loop --------------------------------------------------------------------------
def check_condition(n_cubes: int, p: float, q: float, episodes: int) -> None:
    """What a cell of any rearrangement table (grid or continuous) must hold, as user errors."""
    if not 0.0 <= p < 1.0 or not 0.0 <= q < 1.0:
        raise NeuroplannerError(f"p {p} and q {q} must lie in [0, 1)")
    if n_cubes < 1:
        raise NeuroplannerError(f"a rearrangement needs at least one cube, got {n_cubes}")
    if episodes < 1:
        raise NeuroplannerError(f"episodes must be at least 1, got {episodes}")


@dataclass(frozen=True)
class Condition:
    """One cell of the table: N cubes on a G x G grid, failure p, disturbance q, episodes."""

    n_cubes: int
    grid: int
    p: float = 0.0
    q: float = 0.0
    episodes: int = 1000
    seed: int = EVAL_SEED
    task: str = "rearrange"

    def __post_init__(self) -> None:
        check_condition(self.n_cubes, self.p, self.q, self.episodes)
        if self.n_cubes > self.grid**2 - 1:
            raise NeuroplannerError(
                f"{self.n_cubes} cubes do not fit a {self.grid}x{self.grid} grid with a buffer"
            )

    @property
    def budget(self) -> int:
        return step_budget(self.n_cubes)

    @property
    def name(self) -> str:
        base = "swap" if self.task == "swap" else f"N={self.n_cubes} G={self.grid}"
        return f"{base} p={self.p} q={self.q}"

    def row(self, planner: str) -> dict[str, Any]:
        """The columns that open every table row of ``planner`` on this condition (a run's,
        a skipped one's, a failed one's alike)."""
        return {
            "planner": planner,
            "condition": self.name,
            "task": self.task,
            "n_cubes": self.n_cubes,
            "grid": self.grid,
            "p": self.p,
            "q": self.q,
            "budget": self.budget,
        }


@dataclass
class Episodes:
    """Per-episode outcome arrays of one policy on one condition (index = episode)."""

    success: np.ndarray
    steps: np.ndarray
    optimal_ref: np.ndarray  # steps an optimal planner needs along this trajectory, Done included
    failures: np.ndarray
    disturbances: np.ndarray
    inapplicable: np.ndarray
    suboptimal: np.ndarray  # decisions that were not optimal
    done_unsolved: np.ndarray  # 1 where the episode ended with Done on an unsolved table
    truncated: np.ndarray
    seconds: float = 0.0
    policy_seconds: float = 0.0  # of ``seconds``, the time spent inside the policy
    trace: dict[int, list[tuple[str, bool]]] = field(default_factory=dict)

    @staticmethod
    def empty(e: int) -> Episodes:
        z = lambda dt=np.int64: np.zeros(e, dt)  # noqa: E731
        return Episodes(z(bool), z(), z(), z(), z(), z(), z(), z(), z(bool))


def run_condition(
    policy: RearrangePolicy, cond: Condition, traces: int = 3, progress: bool = False
) -> Episodes:
    """Every episode of ``cond`` at once, until Done or the step budget 20 N + 100."""
    tasks = make_tasks(cond.n_cubes, cond.grid, cond.episodes, cond.seed, cond.task)
    return run_tasks(policy, tasks, cond.p, cond.q, cond.budget, traces, progress)


def run_tasks(
    policy: RearrangePolicy,
    tasks: TaskBatch,
    p: float,
    q: float,
    budget: int,
    traces: int = 3,
    progress: bool = False,
) -> Episodes:
    """The batched closed loop over ``tasks`` (see the module docstring for the draws)."""
    e, g = tasks.episodes, tasks.grid
    cells = g * g
    pos = tasks.start.copy()
    held = np.full(e, -1, np.int64)
    occ = occupancy(pos, cells)
    attempts = np.zeros(e, np.int64)
    out = Episodes.empty(e)
    out.optimal_ref += batch_optimal_cost(tasks.goal, pos, held, occ) + 1
    log = _Log(e, budget)
    live = np.ones(e, bool)
    t0 = time.perf_counter()
    policy.reset_batch(tasks)
    world = _World(tasks, pos, held, occ)
    while live.any():
        rows = np.flatnonzero(live)
        state = StateBatch(pos[rows], held[rows])
        tp = time.perf_counter()
        acts = policy.act_batch(state.take(np.arange(len(rows))), rows)
        out.policy_seconds += time.perf_counter() - tp
        if len(acts.kind) != len(rows):
            raise NeuroplannerError(
                f"{policy.name} returned {len(acts.kind)} actions for {len(rows)} rows"
            )
        sub = tasks.take(rows)
        s = batch_structure(sub.goal, state.pos, occ, rows)
        out.suboptimal[rows] += ~optimal_mask(sub, state, acts, occ, rows, s)
        cost = structure_cost(s, state.pos, state.held)
        out.steps[rows] += 1
        log.write(rows, out.steps[rows] - 1, acts)
        stop = acts.kind == STOP
        solved = world.solved(rows)
        out.success[rows[stop]] = solved[stop]
        out.done_unsolved[rows[stop & ~solved]] += 1
        live[rows[stop]] = False
        act_rows = rows[~stop]
        failed = world.step(act_rows, _take(acts, ~stop), cost[~stop], attempts, p, out)
        log.failed[failed, out.steps[failed] - 1] = True
        world.disturb(act_rows, out.steps[act_rows] - 1, q, out)
        over = live & (out.steps >= budget)
        out.truncated[over] = True
        live[over] = False
        if progress:
            print(f"\r{policy.name}: {int(live.sum())} live", end="", flush=True)
    if progress:
        print()
    out.seconds = time.perf_counter() - t0
    for r in np.flatnonzero(~out.success)[:traces]:
        out.trace[int(r)] = log.episode(int(r), int(out.steps[r]), g)
    return out


class _Log:
    """Every decision of every episode, as arrays (E, budget), for the failing traces."""

    def __init__(self, episodes: int, budget: int) -> None:
        self.kind = np.zeros((episodes, budget), np.int8)
        self.cube = np.zeros((episodes, budget), np.int32)
        self.cell = np.zeros((episodes, budget), np.int32)
        self.failed = np.zeros((episodes, budget), bool)

    def write(self, rows: np.ndarray, t: np.ndarray, acts: ActionBatch) -> None:
        self.kind[rows, t], self.cube[rows, t], self.cell[rows, t] = acts.kind, acts.cube, acts.cell

    def episode(self, r: int, steps: int, grid: int) -> list[tuple[str, bool]]:
        acts = ActionBatch(self.kind[r, :steps], self.cube[r, :steps], self.cell[r, :steps])
        return [(str(acts.action(i, grid)), bool(self.failed[r, i])) for i in range(steps)]


def _take(acts: ActionBatch, m: np.ndarray) -> ActionBatch:
    return ActionBatch(acts.kind[m], acts.cube[m], acts.cell[m])


@dataclass
class _World:
    """The arrays the loop mutates: cube cells, the gripper, the occupancy grid."""

    tasks: TaskBatch
    pos: np.ndarray
    held: np.ndarray
    occ: np.ndarray

    def solved(self, rows: np.ndarray) -> np.ndarray:
        return (self.held[rows] < 0) & (self.pos[rows] == self.tasks.goal[rows]).all(1)

    def cost(self, rows: np.ndarray) -> np.ndarray:
        goal = self.tasks.goal[rows]
        return batch_optimal_cost(goal, self.pos[rows], self.held[rows], self.occ, rows)

    def step(
        self,
        rows: np.ndarray,
        acts: ActionBatch,
        cost: np.ndarray,
        attempts: np.ndarray,
        p: float,
        out: Episodes,
    ) -> np.ndarray:
        """Apply Pick/Place to ``rows``; inapplicable ones change nothing (shield off).
        Returns the rows whose attempt failed."""
        n, cells = self.tasks.n_cubes, self.tasks.grid**2
        empty = self.held[rows] < 0
        is_pick = (acts.kind == PICK) & empty & (acts.cube >= 0) & (acts.cube < n)
        t = np.clip(acts.cell, 0, cells - 1)
        is_place = (acts.kind == PLACE) & ~empty & (acts.cell >= 0) & (self.occ[rows, t] < 0)
        ok = is_pick | is_place
        out.inapplicable[rows[~ok]] += 1
        rows, acts, is_pick, t, cost = rows[ok], _take(acts, ok), is_pick[ok], t[ok], cost[ok]
        seeds = self.tasks.seeds[rows]
        fail = uniform(seeds, attempts[rows], _FAIL) < p
        drop_u = uniform(seeds, attempts[rows], _DROP)
        attempts[rows] += 1
        out.failures[rows] += fail
        before = cost[fail]
        pk = rows[is_pick & ~fail]  # a failed pick changes nothing
        cubes = acts.cube[is_pick & ~fail]
        self.occ[pk, self.pos[pk, cubes]] = -1
        self.pos[pk, cubes] = -1
        self.held[pk] = cubes
        pl = ~is_pick
        target = t[pl].copy()
        fr = fail[pl]
        if fr.any():  # a failed place: a uniformly random free cell other than the target
            free = self.occ[rows[pl][fr]] < 0
            free[np.arange(int(fr.sum())), target[fr]] = False
            target[fr] = _kth_true(free, drop_u[pl][fr])
        prow = rows[pl]
        hc = self.held[prow]
        self.pos[prow, hc] = target
        self.occ[prow, target] = hc
        self.held[prow] = -1
        out.optimal_ref[rows[fail]] += 1 + self.cost(rows[fail]) - before
        return rows[fail]

    def disturb(self, rows: np.ndarray, step: np.ndarray, q: float, out: Episodes) -> None:
        """With probability q per step, one table cube moves to a uniformly random free cell."""
        if q == 0.0 or not len(rows):
            return
        seeds = self.tasks.seeds[rows]
        hit = uniform(seeds, step, _DIST) < q
        hit[hit] = (self.pos[rows[hit]] >= 0).any(1)  # someone must be on the table
        rows, seeds, step = rows[hit], seeds[hit], step[hit]
        if not len(rows):
            return
        before = self.cost(rows)
        cube = _kth_true(self.pos[rows] >= 0, uniform(seeds, step, _DIST_CUBE))
        dest = _kth_true(self.occ[rows] < 0, uniform(seeds, step, _DIST_CELL))
        self.occ[rows, self.pos[rows, cube]] = -1
        self.pos[rows, cube] = dest
        self.occ[rows, dest] = cube
        out.disturbances[rows] += 1
        out.optimal_ref[rows] += self.cost(rows) - before


# --- the record ------------------------------------------------------------------------------
def summarize(ep: Episodes, expert: Episodes | None = None, interventions: int = 0) -> dict:
    """The rollout record (the keys of evaluation.rollout.summarize_rollouts) plus the
    rearrangement measures: steps over the optimal steps on this trajectory, suboptimal
    decisions, Done on an unsolved table, truncations, disturbances."""
    n = len(ep.success)
    ok = ep.success
    lo, hi = wilson(int(ok.sum()), n)
    over_expert: float | None
    extra: float | None
    if expert is not None:
        both = ok & expert.success
        over_expert = float(ep.steps[both].sum() / max(1, expert.steps[both].sum()))
        extra = float((ep.steps[both] - expert.steps[both]).mean()) if both.any() else 0.0
    else:  # no expert run to compare with: JSON null, not NaN
        over_expert, extra = None, None
    decisions = int(ep.steps.sum())
    return {
        "episodes": n,
        "success": round(100 * float(ok.mean()), 3),
        "ci_low": round(lo, 3),
        "ci_high": round(hi, 3),
        "mean_steps": round(float(ep.steps.mean()), 3),
        "steps_over_expert": None if over_expert is None else round(over_expert, 4),
        "extra_steps_mean": None if extra is None else round(extra, 3),
        "steps_over_optimal": round(
            float(ep.steps[ok].sum() / max(1, ep.optimal_ref[ok].sum())), 4
        ),
        "failures_recovered": int(ep.failures[ok].sum()),
        "failures_total": int(ep.failures.sum()),
        "disturbances_total": int(ep.disturbances.sum()),
        "shield_interventions": int(interventions),
        "inapplicable": int(ep.inapplicable.sum()),
        "suboptimal_decisions": int(ep.suboptimal.sum()),
        "optimal_decisions_pct": round(100 * (1 - ep.suboptimal.sum() / max(1, decisions)), 4),
        "done_unsolved": int(ep.done_unsolved.sum()),
        "truncated": int(ep.truncated.sum()),
        "seconds": round(ep.seconds, 3),
        "policy_seconds": round(ep.policy_seconds, 3),
        "failing_traces": [
            {
                "episode": r,
                "steps": int(ep.steps[r]),
                "listing": _listing(tr),
            }
            for r, tr in ep.trace.items()
        ],
    }


def _listing(trace: list[tuple[str, bool]], limit: int = 200) -> str:
    """The thesis's listing, clipped to its last ``limit`` lines (where an episode goes wrong
    is usually at its end)."""
    lines = [f"{a};" + ("  // failed!" if f else "") for a, f in trace]
    if len(lines) > limit:
        lines = [f"... {len(lines) - limit} earlier steps", *lines[-limit:]]
    return "\n".join(lines)


# --- the table ---------------------------------------------------------------------------------
SEEN = ((2, 10), (4, 10))
UNSEEN = ((8, 10), (16, 10), (32, 16), (64, 16), (64, 32), (128, 32))
TABLE_P = (0.0, 0.2, 0.45)
TABLE_Q = (0.0, 0.05)


def table_conditions(
    sizes: Sequence[tuple[int, int]] = SEEN + UNSEEN,
    ps: Sequence[float] = TABLE_P,
    qs: Sequence[float] = TABLE_Q,
    episodes: int = 1000,
    swap_episodes: int = 10_000,
) -> list[Condition]:
    """The issue's table: every size at every p and q, then the thesis's swap at p 0.6."""
    out = [Condition(n, g, p, q, episodes) for n, g in sizes for p in ps for q in qs]
    if swap_episodes:
        out.append(Condition(2, 10, 0.6, 0.0, swap_episodes, task="swap"))
    return out


@dataclass(frozen=True)
class Entry:
    """A planner in the table: ``make(cond)`` builds it for a condition, or returns None where
    it cannot run (a fixed-input network at another N); ``max_episodes`` caps slow ones and
    ``max_cubes`` skips sizes they cannot finish."""

    name: str
    make: Callable[[Condition], RearrangePolicy | None]
    max_episodes: int | None = None
    max_cubes: int | None = None
    interventions: Callable[[RearrangePolicy], int] = lambda _pol: 0
    hide_skipped: bool = False  # leave conditions it does not run out of the table


def build_table(
    entries: Sequence[Entry],
    conditions: Sequence[Condition],
    progress: Callable[[str], None] | None = None,
) -> list[dict]:
    """One row per (condition, planner), all on the same seeds; the expert runs on each
    condition (and on each reduced episode count) to give ``steps_over_expert``."""
    rows: list[dict] = []
    for cond in conditions:
        experts: dict[int, Episodes] = {}
        for ent in entries:
            row = cond.row(ent.name)
            pol = None if ent.max_cubes and cond.n_cubes > ent.max_cubes else ent.make(cond)
            if pol is None:
                if not ent.hide_skipped:
                    rows.append({**row, "episodes": 0, "skipped": True})
                continue
            c = (
                cond
                if not ent.max_episodes
                else replace(cond, episodes=min(cond.episodes, ent.max_episodes))
            )
            if c.episodes not in experts:
                experts[c.episodes] = run_condition(ExpertPolicy(), c, traces=0)
            ep = run_condition(pol, c)
            rows.append({**row, **summarize(ep, experts[c.episodes], ent.interventions(pol))})
            if progress:
                r = rows[-1]
                progress(
                    f"{cond.name} {ent.name}: {r['success']} % ({r['ci_low']}) in {r['seconds']} s"
                )
    return rows


def table_compact(rows: Sequence[dict], planners: Sequence[str]) -> str:
    """One line per planner and size, one column per (p, q): success % and, in brackets, the
    95 % lower bound; then the worst lower bound and the worst steps over optimal."""
    pq = list(dict.fromkeys((r["p"], r["q"]) for r in rows if r["task"] == "rearrange"))
    head = "| planner | N, G | " + " | ".join(f"p {p}, q {q}" for p, q in pq) + " |\n"
    head += "|---|---|" + "---|" * len(pq) + "\n"
    lines = []
    for name in planners:
        mine = [r for r in rows if r["planner"] == name and not r.get("skipped")]
        sizes = dict.fromkeys((r["n_cubes"], r["grid"]) for r in mine if r["task"] == "rearrange")
        for n, g in sizes:
            cell = {
                (r["p"], r["q"]): f"{r['success']:g} ({r['ci_low']:.1f}; {r['episodes']})"
                for r in mine
                if r["task"] == "rearrange" and (r["n_cubes"], r["grid"]) == (n, g)
            }
            lines.append(
                f"| {name} | {n}, {g} | " + " | ".join(cell.get(k, "—") for k in pq) + " |"
            )
    out = head + "\n".join(lines) + "\n"
    out += "\nCells: success % (95 % Wilson lower bound; episodes).\n"
    for name in planners:
        mine = [r for r in rows if r["planner"] == name and not r.get("skipped")]
        if mine:
            worst = min(mine, key=lambda r: r["ci_low"])
            steps = max(r["steps_over_optimal"] for r in mine)
            over = max(r["steps_over_expert"] for r in mine)
            swap = [r for r in mine if r["task"] == "swap"]
            out += (
                f"- {name}: worst lower bound {worst['ci_low']:.2f} % ({worst['condition']}); "
                f"steps / optimal at most {steps}; steps / expert at most {over}"
                + (
                    f"; swap p 0.6: {swap[0]['success']:g} % of {swap[0]['episodes']}"
                    if swap
                    else ""
                )
                + "\n"
            )
    return out


def table_markdown(rows: Sequence[dict]) -> str:
    """The README table: one line per condition and planner."""
    head = (
        "| condition | planner | episodes | success % | 95% CI | steps / expert | "
        "steps / optimal | optimal decisions % | Done unsolved | inapplicable |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        if r.get("skipped"):
            lines.append(f"| {r['condition']} | {r['planner']} | — | — | — | — | — | — | — | — |")
            continue
        lines.append(
            f"| {r['condition']} | {r['planner']} | {r['episodes']} | {r['success']} | "
            f"{r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['steps_over_expert']} | "
            f"{r['steps_over_optimal']} | {r['optimal_decisions_pct']} | {r['done_unsolved']} | "
            f"{r['inapplicable']} |"
        )
    return head + "\n".join(lines) + "\n"


# --- the Done scan: any legal state, not only the ones an expert visits ----------------------
def random_tasks(n_cubes: int, grid: int, count: int, rng: np.random.Generator) -> TaskBatch:
    """``count`` uniform tasks at once (vectorised random_task: goals, a buffer clear of every
    goal, starts clear of the buffer)."""
    cells = grid * grid
    if n_cubes > cells - 1:
        raise NeuroplannerError(f"{n_cubes} cubes do not fit a {grid}x{grid} grid with a buffer")
    perm = np.argsort(rng.random((count, cells)), 1)
    goal, buffer = perm[:, :n_cubes], perm[:, n_cubes]
    keys = rng.random((count, cells))
    keys[np.arange(count), buffer] = 2.0
    start = np.argsort(keys, 1)[:, :n_cubes]
    return TaskBatch(grid, start, goal, buffer, np.arange(count, dtype=np.int64))


def random_states(
    tasks: TaskBatch, rng: np.random.Generator, near: np.ndarray, held: np.ndarray
) -> StateBatch:
    """Legal states of ``tasks``: uniform arrangements where ``near`` is False; where it is
    True, the goal arrangement with k of the cubes (k uniform in 1..N) moved to random cells
    (the states close to done, where a premature Done is most tempting). Where ``held``, one
    random cube is in the gripper. Any cell may be taken, the buffer and others' goals too."""
    e, n, cells = tasks.episodes, tasks.n_cubes, tasks.grid**2
    r = np.arange(e)[:, None]
    pos = np.argsort(rng.random((e, cells)), 1)[:, :n]
    k = rng.integers(1, n + 1, size=e)
    rank = np.argsort(np.argsort(rng.random((e, n)), 1), 1)
    moved = rank < k[:, None]
    keys = rng.random((e, cells))
    keys[np.broadcast_to(r, (e, n))[~moved], tasks.goal[~moved]] = 2.0  # kept cubes stay home
    fresh = np.argsort(keys, 1)[r, rank]
    near_pos = np.where(moved, fresh, tasks.goal)
    pos = np.where(near[:, None], near_pos, pos)
    hold = np.where(held, rng.integers(0, n, size=e), -1)
    pos[np.flatnonzero(held), hold[held]] = -1
    return StateBatch(pos, hold)


def done_scan(
    policy: RearrangePolicy,
    n_cubes: int,
    grid: int,
    states: int = 1_000_000,
    seed: int = EVAL_SEED,
    chunk: int = 20_000,
) -> dict:
    """One decision on each of ``states`` random legal states (half uniform, half near the
    goal; half of each with a cube in the gripper), each with its own random task given at
    reset: how often the planner says Done on an unsolved table, on the hand-empty unsolved
    ones (the states no failure of the thesis's swap produces), and how often it is optimal."""
    rng = np.random.default_rng(seed)
    keys = (
        "states",
        "unsolved",
        "done_unsolved",
        "hand_empty_unsolved",
        "done_hand_empty_unsolved",
        "solved",
        "done_solved",
        "inapplicable",
        "optimal",
    )
    tot = dict.fromkeys(keys, 0)
    t0 = time.perf_counter()
    for lo in range(0, states, chunk):
        c = min(chunk, states - lo)
        tasks = random_tasks(n_cubes, grid, c, rng)
        near, held = rng.random(c) < 0.5, rng.random(c) < 0.5
        st = random_states(tasks, rng, near, held)
        policy.reset_batch(tasks)
        acts = policy.act_batch(st.take(np.arange(c)), np.arange(c))
        occ = occupancy(st.pos, grid * grid)
        solved = (st.held < 0) & (st.pos == tasks.goal).all(1)
        done = acts.kind == STOP
        empty = st.held < 0
        tot["states"] += c
        tot["unsolved"] += int((~solved).sum())
        tot["done_unsolved"] += int((done & ~solved).sum())
        tot["hand_empty_unsolved"] += int((empty & ~solved).sum())
        tot["done_hand_empty_unsolved"] += int((done & empty & ~solved).sum())
        tot["solved"] += int(solved.sum())
        tot["done_solved"] += int((done & solved).sum())
        tot["inapplicable"] += int((~_applicable(st, acts, occ, n_cubes)).sum())
        tot["optimal"] += int(optimal_mask(tasks, st, acts, occ).sum())
    out: dict = {"planner": policy.name, "n_cubes": n_cubes, "grid": grid, **tot}
    out["optimal_pct"] = round(100 * tot["optimal"] / max(1, tot["states"]), 4)
    out["seconds"] = round(time.perf_counter() - t0, 2)
    out["seed"] = seed
    return out


def _applicable(st: StateBatch, acts: ActionBatch, occ: np.ndarray, n: int) -> np.ndarray:
    """STRIPS applicability per row (Done always applies)."""
    empty = st.held < 0
    cells = occ.shape[1]
    t = np.clip(acts.cell, 0, cells - 1)
    ok_pick = (acts.kind == PICK) & empty & (acts.cube >= 0) & (acts.cube < n)
    ok_place = (
        (acts.kind == PLACE)
        & ~empty
        & (acts.cell >= 0)
        & (acts.cell < cells)
        & (occ[np.arange(len(t)), t] < 0)
    )
    return ok_pick | ok_place | (acts.kind == STOP)


SCAN_SIZES = ((2, 10), (8, 10), (32, 16))  # the N = 2, 8 and 32, on table grids


def scan_markdown(scans: Sequence[dict]) -> str:
    """The Done-scan table: premature Done among all unsolved and hand-empty unsolved states."""
    head = (
        "| planner | N, G | states | Done on unsolved | Done on hand-empty unsolved | "
        "optimal decisions % | inapplicable |\n|---|---|---|---|---|---|---|\n"
    )
    return head + "".join(
        f"| {s['planner']} | {s['n_cubes']}, {s['grid']} | {s['states']} | "
        f"{s['done_unsolved']} / {s['unsolved']} | "
        f"{s['done_hand_empty_unsolved']} / {s['hand_empty_unsolved']} | {s['optimal_pct']} | "
        f"{s['inapplicable']} |\n"
        for s in scans
    )


# --- latency at batch 1 ----------------------------------------------------------------------
SWEEP_GRID = {1: 10, 2: 10, 4: 10, 8: 10, 16: 10, 32: 16, 64: 16, 128: 32}


def trajectory_states(
    n_cubes: int, grid: int, decisions: int, seed: int
) -> list[tuple[Task, list[State]]]:
    """Episodes of the expert under failures (p 0.2): the states a planner really meets, as
    (task, states) pairs with ``decisions`` states in all."""
    from neuroplanner.world.rearrange import expert_action

    dom, rng, out, left = Domain(grid), np.random.default_rng(seed), [], decisions
    while left > 0:
        task = random_task(dom, n_cubes, rng)
        state, seen = task.initial_state, []
        while left > 0:
            seen.append(state)
            left -= 1
            a = expert_action(dom, task, state)
            if a.kind is Primitive.DONE:
                break
            fail = rng.random() < 0.2
            state = dom.apply_failed(state, a, rng) if fail else dom.apply(state, a)
        out.append((task, seen))
    return out


def decision_latency(
    make: Callable[[Domain], StepPolicy],
    n_cubes: int,
    grid: int,
    decisions: int = 100,
    runs: int = 5,
    seed: int = 0,
) -> dict:
    """Seconds per batch-1 ``act`` (reset excluded) along expert trajectories: each run times
    the same ``decisions`` decisions; the record gives the median and the min-max over runs
    of the per-run mean."""
    eps = trajectory_states(n_cubes, grid, decisions, seed)
    dom = Domain(grid)
    per_run = []
    for _ in range(runs):
        spent = 0.0
        for task, states in eps:
            pol = make(dom)
            pol.reset(task)
            for s in states:
                t = time.perf_counter()
                pol.act(s)
                spent += time.perf_counter() - t
        per_run.append(spent / decisions)
    return {
        "n_cubes": n_cubes,
        "grid": grid,
        "decisions": decisions,
        "runs": runs,
        "median_s": float(np.median(per_run)),
        "min_s": float(np.min(per_run)),
        "max_s": float(np.max(per_run)),
    }


def latency_sweep(
    name: str,
    make: Callable[[Domain], StepPolicy],
    sizes: Sequence[int] = (2, 4, 8, 16, 32, 64, 128),
    decisions: int = 100,
    runs: int = 5,
    stop_above_s: float | None = None,
) -> list[dict]:
    """:func:`decision_latency` for each N (grid from :data:`SWEEP_GRID`); with
    ``stop_above_s``, the sweep ends after the first N whose median exceeds it."""
    out = []
    for n in sizes:
        rec = {"planner": name, **decision_latency(make, n, SWEEP_GRID.get(n, 32), decisions, runs)}
        out.append(rec)
        if stop_above_s is not None and rec["median_s"] > stop_above_s:
            break
    return out


def sweep_plot(
    table: Sequence[dict],
    latency: Sequence[dict],
    path: str | object,
    p: float = 0.45,
    q: float = 0.05,
    sizes: Sequence[tuple[int, int]] | None = None,
) -> None:
    """The success-and-latency-against-N figure: left, success (95 % interval) per planner at
    (p, q) on ``sizes`` (default: the issue's table sizes, SEEN + UNSEEN); right, seconds per
    batch-1 decision (median, min-max bars) per planner, log scale."""
    from pathlib import Path

    from neuroplanner.plots import _plt, _save

    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = [
        r
        for r in table
        if not r.get("skipped")
        and r.get("task") == "rearrange"
        and r["episodes"] >= 100
        and (r["n_cubes"], r["grid"]) in set(sizes if sizes is not None else SEEN + UNSEEN)
    ]
    for name in dict.fromkeys(r["planner"] for r in rows):
        pts = sorted(
            (r["n_cubes"], r["grid"], r["success"], r["ci_low"], r["ci_high"])
            for r in rows
            if r["planner"] == name and r["p"] == p and r["q"] == q
        )
        if not pts:
            continue
        x = [f"{n}/{g}" for n, g, *_ in pts]
        y = np.array([s for *_, s, _, _ in pts])
        err = np.array([[s - lo for *_, s, lo, _ in pts], [hi - s for *_, s, _, hi in pts]])
        a1.errorbar(x, y, yerr=err, marker="o", capsize=3, label=name)
    a1.set_xlabel("cubes / grid")
    a1.set_ylabel("success % (95 % Wilson interval)")
    a1.set_title(f"closed-loop success, p={p}, q={q}, shield off (>= 100 episodes)")
    if a1.lines:
        a1.legend(fontsize=8)
    for name in dict.fromkeys(r["planner"] for r in latency):
        lat = sorted(
            (r["n_cubes"], r["median_s"], r["min_s"], r["max_s"])
            for r in latency
            if r["planner"] == name and r["median_s"] is not None
        )
        n = np.array([t[0] for t in lat])
        med = np.array([t[1] for t in lat])
        err = np.array([[t[1] - t[2] for t in lat], [t[3] - t[1] for t in lat]])
        a2.errorbar(n, med, yerr=err, marker="o", capsize=3, label=name)
    a2.axhline(10.0, color="grey", ls=":", lw=1)
    a2.set_xscale("log", base=2)
    a2.set_yscale("log")
    a2.set_xlabel("cubes N")
    a2.set_ylabel("seconds per decision (batch 1, CPU)")
    a2.set_title("time per decision")
    a2.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, Path(str(path)))


# --- entry points for the CLI ------------------------------------------------------------------
def harness_policy(run: str) -> tuple[RearrangePolicy, Any]:
    """``"expert"`` or a learned planner's model directory, as a harness policy (and the
    planner object, None for the expert)."""
    if run == "expert":
        return ExpertPolicy(), None
    try:
        from neuroplanner.online.rearrange import load_rearrange_planner
    except ImportError:
        raise NeuroplannerError(
            "this install has no learned rearrangement planner: use 'expert'"
        ) from None
    planner = load_rearrange_planner(run)
    return PlannerPolicy(planner, str(run)), planner


def rollout(run: str, cond: Condition, traces: int = 3) -> dict:
    """``neuroplanner rollout RUN --cubes N --grid G --p P --disturb Q``: the record of one
    condition, with the expert on the same episodes for ``steps_over_expert``."""
    pol, _ = harness_policy(run)
    ex = run_condition(ExpertPolicy(), cond, traces=0)
    ep = ex if run == "expert" else run_condition(pol, cond, traces)
    return {
        "planner": run,
        "condition": cond.name,
        "n_cubes": cond.n_cubes,
        "grid": cond.grid,
        "p": cond.p,
        "q": cond.q,
        "budget": cond.budget,
        "seed": cond.seed,
        **summarize(ep, ex),
    }


def sweep_cubes(
    run: str,
    path: str | object,
    sizes: Sequence[tuple[int, int]] = SEEN + UNSEEN,
    p: float = 0.45,
    q: float = 0.05,
    episodes: int = 1000,
    replan: Sequence[dict] = (),
    latency_sizes: Sequence[int] = (2, 4, 8, 16, 32, 64, 128),
) -> dict:
    """``--sweep-cubes``: success against N at (p, q) and batch-1 latency against N, beside
    the replanners' rows ``replan`` (bench/bench_replan_rearrange.py's ``measure``), as a PNG."""
    pol, planner = harness_policy(run)
    rows = [
        {"planner": run, **rollout(run, Condition(n, g, p, q, episodes)), "task": "rearrange"}
        for n, g in sizes
    ]
    make = ExpertStep if planner is None else pol.bound  # type: ignore[attr-defined]
    latency = [*latency_sweep(run, make, latency_sizes), *replan]
    sweep_plot(rows, latency, path, p, q, sizes)
    return {"rows": rows, "latency": latency}
