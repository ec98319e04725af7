"""Where the held cube goes on a crowded table, when no candidate cell can take it well.

The relational planner parks a held cube (its goal taken) on a candidate cell: the buffer or
one of the 24 cells around it, which the certificate
(``networks.relational_certificate.certify``) shows
it always prefers when one of them is free and nobody's goal. On a crowded table none may be:

1. **A free non-goal cell exists, but outside the buffer's 5x5 block** (possible from G = 4 up).
   It is added as a candidate: the nearest one to the buffer (in the candidates' own order:
   ring, then Manhattan distance, then offset). Its signature is the certificate's
   "free non-goal cell" (hand full, codes {4}), whose score beats every other candidate, Pick
   and Done by the certified margins, so the network's argmax over the extended candidates is
   that cell; :func:`crowded_place` returns it without scoring it again.
2. **Every free cell is some cube's goal** (e.g. 7+ cubes on 3x3, 14+ on 4x4, once cubes stand
   on the buffer and the spare cells). Then the optimal Places are the free cells other than
   the goal of the held cube's chain head (placing it there closes a cycle). The network cannot
   tell those goals apart (every free goal shows the same signature, codes {2, 4}), and the
   shipped model scores them below Done, so here the planner follows a **rule**, not the
   network: the first such cell in the same order. It is the expert's rule
   (``world.rearrange.is_optimal``), computed from the spec kept at reset and the state.

Both cases are decided only where they apply (hand full, the held cube's goal taken, no free
non-goal candidate); everywhere else the network decides alone, unchanged.
"""

from __future__ import annotations

import numpy as np


def crowded_place(
    goal: np.ndarray,
    buffer: np.ndarray,
    pos: np.ndarray,
    held: np.ndarray,
    cand: np.ndarray,
    grid: int,
    chosen: np.ndarray | None = None,
) -> np.ndarray:
    """(E,) the cell a held cube must go to on a crowded table, -1 in every other row.

    ``goal`` (E, N), ``buffer`` (E,), ``pos`` (E, N) with -1 while held, ``held`` (E,) with -1
    for an empty hand, ``cand`` (E, M) the candidate cells (-1 off the table), cells as
    ``x * grid + y``. ``chosen`` (E,), the network's Place cell (-1 for another action), lets
    the common rows out early: a free cell that is nobody's goal, or the held cube's own free
    goal, means the network's choice stands."""
    e, n = pos.shape
    out = np.full(e, -1, np.int64)
    hold = held >= 0
    if not hold.any():
        return out
    if chosen is not None:
        c = chosen[:, None]
        own = goal[np.arange(e), np.maximum(held, 0)] == chosen
        fine = (chosen >= 0) & ~(pos == c).any(1) & (own | ~(goal == c).any(1))
        hold &= ~fine
    rows = np.flatnonzero(hold)
    if not len(rows):
        return out
    cells = grid * grid
    k = len(rows)
    rr = np.arange(k)[:, None]
    p, g, h = pos[rows], goal[rows], held[rows]
    occ = np.full((k, cells + 1), -1, np.int64)  # column ``cells``: "no cell"
    occ[rr, np.where(p >= 0, p, cells)] = np.arange(n)[None]
    occ[:, cells] = -1
    blocked = occ[rr[:, 0], g[rr[:, 0], h]] >= 0
    is_goal = np.zeros((k, cells + 1), bool)
    is_goal[rr, g] = True
    free_ng = (occ < 0) & ~is_goal
    free_ng[:, cells] = False
    c = cand[rows]
    has_cand = (free_ng[rr, np.where(c >= 0, c, cells)] & (c >= 0)).any(1)
    need = np.flatnonzero(blocked & ~has_cand)
    if not len(need):
        return out
    key = _ring_key(buffer[rows[need]], grid)  # (K, cells)
    spill = free_ng[need, :cells]
    some = spill.any(1)
    pick_ng = np.where(spill, key, np.iinfo(np.int64).max).argmin(1)
    # no free non-goal cell anywhere: any free cell but the goal of the held cube's chain head
    head = _chain_head(occ[need], g[need], h[need])
    bad = g[need][np.arange(len(need)), head]
    free = occ[need, :cells] < 0
    free[np.arange(len(need)), bad] = False
    pick_goal = np.where(free, key, np.iinfo(np.int64).max).argmin(1)
    out[rows[need]] = np.where(some, pick_ng, pick_goal)
    return out


def _ring_key(buffer: np.ndarray, grid: int) -> np.ndarray:
    """(K, G*G) an order of the cells around each buffer: the candidates' (OFFSETS) order,
    extended to the whole table (ring, then Manhattan distance, then dx, then dy)."""
    x, y = np.divmod(np.arange(grid * grid), grid)
    dx = x[None] - (buffer // grid)[:, None]
    dy = y[None] - (buffer % grid)[:, None]
    ring = np.maximum(abs(dx), abs(dy))
    span = 2 * grid + 1
    return ((ring * span * 2 + abs(dx) + abs(dy)) * span + dx + grid) * span + dy + grid


def _chain_head(occ: np.ndarray, goal: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The head of each held cube's chain: follow "the cube on my goal" to a cube whose goal is
    free (the held cube stands nowhere, so the walk cannot come back to it)."""
    r = np.arange(len(held))
    cur = occ[r, goal[r, held]]
    nxt = occ[r, goal[r, cur]]
    go = np.flatnonzero(nxt >= 0)
    while len(go):
        cur[go] = nxt[go]
        nxt[go] = occ[go, goal[go, cur[go]]]
        go = go[nxt[go] >= 0]
    return cur
