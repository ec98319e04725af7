"""The optimal expert's reasoning, batched over episodes (held equal to
:mod:`neuroplanner.world.rearrange` by ``tests/test_rearrange_eval.py``), and the one batched
copy of the domain's applicability (held equal to ``Domain.preconditions`` by
``tests/test_rearrange_eval.py::test_batched_applicability_is_the_domains``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroplanner.world.rearrange_batch import (
    PICK,
    PLACE,
    STOP,
    ActionBatch,
    StateBatch,
    TaskBatch,
    occupancy,
)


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


def applicable(
    held: np.ndarray, occ: np.ndarray, acts: ActionBatch, n: int, rows: np.ndarray | None = None
) -> np.ndarray:
    """STRIPS applicability per row, the batched copy of ``Domain.preconditions`` (a test
        holds the two equal): Pick needs the hand empty and a cube index that exists; Place needs a
        held cube and a free cell on the grid; Done always applies. ``held`` (E,) is the held cube
        or -1, ``occ`` the occupancy (-1: free) of those rows, or of every episode when ``rows``
    says which row of ``occ`` each one is; ``acts`` the rows' actions."""
    empty = held < 0
    cells = occ.shape[1]
    on_grid = (acts.cell >= 0) & (acts.cell < cells)
    t = np.where(on_grid, acts.cell, 0)
    ok_pick = (acts.kind == PICK) & empty & (acts.cube >= 0) & (acts.cube < n)
    r = np.arange(len(t)) if rows is None else rows
    ok_place = (acts.kind == PLACE) & ~empty & on_grid & (occ[r, t] < 0)
    return ok_pick | ok_place | (acts.kind == STOP)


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
