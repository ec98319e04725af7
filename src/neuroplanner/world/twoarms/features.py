"""Object-centric options for one arm's decision, as relation bits (no torch).

The learned two-arm policy (``networks/twoarms.py``) scores, for one arm, every option it has:
Wait, Pick of each cube it reaches (hand empty), or Place on each free cell it reaches
(holding). Each option is described only by relations — between the cube or cell, the goals,
the two arms' reach and what the other arm does this tick — so nothing is sized by N, the grid
or the split: one vector of bits per option, however many options there are.

The arms decide in turn (empty hands first, then holding, left before right); the second sees
the first's choice (``other``). Relations that need a chain of goals (is this cube in a
cycle, whose chain head's goal is this cell) the policy derives itself from the task it was
given at reset; the environment's observation carries only positions and hands.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from neuroplanner.world.domain import Task
from neuroplanner.world.twoarms.rules import (
    LEFT,
    RIGHT,
    WAIT,
    ArmAction,
    Op,
    TwoArmDomain,
    TwoArmState,
    arm_pick,
    arm_place,
)

PICK_BITS = (
    "on_goal",
    "i_reach_goal",
    "other_reaches_cube",
    "other_reaches_goal",
    "cube_in_band",
    "goal_free",
    "goal_emptied_by_other",
    "goal_targeted_by_other",
    "blocks_a_goal",
    "in_cycle",
)
PLACE_BITS = (
    "is_goal_of_held",
    "is_buffer",
    "is_other_goal",
    "in_band",
    "i_reach_goal_of_held",
    "goal_of_held_free",
    "goal_of_held_emptied_by_other",
    "is_chain_head_goal",
    "other_reaches_cell",
    "other_reaches_goal_of_held",
)
WAIT_BITS = (
    "hand_empty",
    "other_waits",
    "other_picks",
    "other_places",
    "other_holding",
    "band_cell_free",
    "band_cell_emptied_by_other",
    "other_holds_a_handover",
)
GLOBAL_BITS = ("g_hand_empty", "g_band_cell_free", "g_other_holding", "g_handover_waits")
N_FEATURES = 3 + len(PICK_BITS) + len(PLACE_BITS) + len(WAIT_BITS) + len(GLOBAL_BITS)


@dataclass(frozen=True)
class Options:
    """One arm's options and their feature rows (M, N_FEATURES), Wait first."""

    actions: tuple[ArmAction, ...]
    features: np.ndarray


def decision_order(state: TwoArmState) -> tuple[int, int]:
    """Empty hands decide first (left before right), then holding hands."""
    return tuple(sorted((LEFT, RIGHT), key=lambda a: (state.held[a] is not None, a)))  # type: ignore[return-value]


def options(
    dom: TwoArmDomain, task: Task, state: TwoArmState, arm: int, other: ArmAction | None
) -> Options:
    """Every option of ``arm`` (none that would conflict with ``other``) and its bits: Wait,
    then the picks in cube order or the places in :meth:`TwoArmDomain.cells` order. Built
    with array operations on the grid (the bits of ``tests/twoarms_reference.py``'s plain
    loops, which this replaced for speed: N 64 spent 80 % of an episode here)."""
    g_n = dom.grid
    n = len(state.positions)
    held = [i for i, p in enumerate(state.positions) if p is None]
    pos = np.array([p if p is not None else (-1.0, -1.0) for p in state.positions], np.float64)
    px, py = pos[:, 0].astype(np.int64), pos[:, 1].astype(np.int64)
    on = px >= 0
    if held:
        on[held] = False
    goal = np.asarray(task.goal, np.float64).reshape(n, 2)
    gx, gy = goal[:, 0].astype(np.int64), goal[:, 1].astype(np.int64)
    idx = np.arange(n)
    occ = np.full((g_n, g_n), -1, np.int64)
    occ[px[on], py[on]] = idx[on]
    goal_of = np.full((g_n, g_n), -1, np.int64)
    goal_of[gx, gy] = idx
    (l_lo, l_hi), (r_lo, r_hi) = dom.column_range(LEFT), dom.column_range(RIGHT)
    lo, hi = dom.column_range(arm)
    o_lo, o_hi = dom.column_range(1 - arm)
    other_arm = 1 - arm
    o = other or WAIT
    emptied: tuple[int, int] | None = None
    if o.kind is Op.PICK and o.cube is not None and state.positions[o.cube] is not None:
        e = state.positions[o.cube]
        assert e is not None
        emptied = (int(e[0]), int(e[1]))
    targeted: tuple[int, int] | None = None
    if o.kind is Op.PLACE and o.target is not None:
        targeted = (int(o.target[0]), int(o.target[1]))
    free = occ < 0
    if targeted is not None:
        free_t = free.copy()
        free_t[targeted] = False
    else:
        free_t = free
    band_free = bool(free_t[r_lo : l_hi + 1].any())
    band_emptied = emptied is not None and r_lo <= emptied[0] <= l_hi
    held_other = state.held[other_arm]
    other_handover = held_other is not None and not o_lo <= gx[held_other] <= o_hi
    both = ((l_lo <= px) & (px <= l_hi) & (l_lo <= gx) & (gx <= l_hi)) | (
        (r_lo <= px) & (px <= r_hi) & (r_lo <= gx) & (gx <= r_hi)
    )
    handover_waits = other_handover or bool((on & ~both).any())
    glob = [state.held[arm] is None, band_free, held_other is not None, handover_waits]
    off_place = 3 + len(PICK_BITS)
    off_wait = off_place + len(PLACE_BITS)
    wait_bits = [
        state.held[arm] is None,
        o.kind is Op.WAIT,
        o.kind is Op.PICK,
        o.kind is Op.PLACE,
        held_other is not None,
        band_free,
        band_emptied,
        other_handover,
    ]
    h = state.held[arm]
    if h is None:
        keep = on & (lo <= px) & (px <= hi)
        if o.kind is Op.PICK and o.cube is not None:
            keep[o.cube] = False
        cs = idx[keep]
        cx, cy, tx, ty = px[cs], py[cs], gx[cs], gy[cs]
        j = occ[tx, ty]
        here_goal = goal_of[cx, cy]
        cyclic = _cyclic(occ, gx, gy, on)
        bits = [
            (cx == tx) & (cy == ty),
            (lo <= tx) & (tx <= hi),
            (o_lo <= cx) & (cx <= o_hi),
            (o_lo <= tx) & (tx <= o_hi),
            (r_lo <= cx) & (cx <= l_hi),
            (j < 0) | (j == cs),
            _at(tx, ty, emptied),
            _at(tx, ty, targeted),
            (here_goal >= 0) & (here_goal != cs),
            np.isin(cs, list(cyclic)),
        ]
        kind, off = 1, 3
        acts = [WAIT, *(_picks(n)[c] for c in cs.tolist())]
    else:
        hx, hy = int(gx[h]), int(gy[h])
        head = _head(_blockers(occ, gx, gy, on), h)
        head_goal = (int(gx[head]), int(gy[head])) if head is not None else None
        buf = (int(task.temp[0]), int(task.temp[1]))
        cell_x, cell_y = _grid(g_n)
        keep = free_t.reshape(-1)[cell_x * g_n + cell_y] & (lo <= cell_x) & (cell_x <= hi)
        ks = np.flatnonzero(keep)
        cx, cy = cell_x[ks], cell_y[ks]
        cell_goal = goal_of[cx, cy]
        m = len(ks)
        bits = [
            (cx == hx) & (cy == hy),
            (cx == buf[0]) & (cy == buf[1]),
            (cell_goal >= 0) & (cell_goal != h),
            (r_lo <= cx) & (cx <= l_hi),
            np.full(m, lo <= hx <= hi),
            np.full(m, occ[hx, hy] < 0),
            np.full(m, emptied == (hx, hy)),
            _at(cx, cy, head_goal),
            (o_lo <= cx) & (cx <= o_hi),
            np.full(m, o_lo <= hx <= o_hi),
        ]
        kind, off = 2, off_place
        places = _places(g_n)
        acts = [WAIT, *(places[k] for k in ks.tolist())]
    m = len(acts) - 1
    rows = np.zeros((m + 1, N_FEATURES), np.float32)
    rows[0, 0] = 1.0
    rows[0, off_wait : off_wait + len(wait_bits)] = wait_bits
    rows[1:, kind] = 1.0
    if m:
        rows[1:, off : off + len(bits)] = np.stack(bits, axis=1)
    rows[:, -len(GLOBAL_BITS) :] = glob
    return Options(tuple(acts), rows)


def _at(x: np.ndarray, y: np.ndarray, cell: tuple[int, int] | None) -> np.ndarray:
    if cell is None:
        return np.zeros(len(x), bool)
    return (x == cell[0]) & (y == cell[1])


@cache
def _grid(g: int) -> tuple[np.ndarray, np.ndarray]:
    """The cells' columns and rows in :meth:`TwoArmDomain.cells` order (column by column)."""
    k = np.arange(g * g)
    return k // g, k % g


@cache
def _places(g: int) -> tuple[ArmAction, ...]:
    return tuple(arm_place(x, y) for x in range(g) for y in range(g))


@cache
def _picks(n: int) -> tuple[ArmAction, ...]:
    return tuple(arm_pick(c) for c in range(n))


def _blockers(occ: np.ndarray, gx: np.ndarray, gy: np.ndarray, on: np.ndarray) -> dict[int, int]:
    """Each misplaced cube's goal-blocker (the cube on its goal), as ``structure`` finds it."""
    b = occ[gx, gy]
    idx = np.arange(len(gx))
    sel = ~(on & (b == idx)) & (b >= 0) & (b != idx)
    return dict(zip(idx[sel].tolist(), b[sel].tolist(), strict=True))


def _cyclic(occ: np.ndarray, gx: np.ndarray, gy: np.ndarray, on: np.ndarray) -> set[int]:
    """The cubes in goal cycles (``structure(...).in_cycles``: the held cube is off the
    table and starts no walk)."""
    blocker = _blockers(occ, gx, gy, on)
    seen: set[int] = set()
    cyclic: set[int] = set()
    for i in sorted(blocker):
        if i in seen or not on[i]:
            continue
        path: list[int] = []
        j: int | None = i
        while j is not None and j not in seen and j not in path:
            path.append(j)
            j = blocker.get(j)
        if j is not None and j in path:
            cyclic.update(path[path.index(j) :])
        seen.update(path)
    return cyclic


def _head(blocker: dict[int, int], cube: int) -> int | None:
    """The head of ``cube``'s chain (``rearrange.chain_head``)."""
    seen = {cube}
    j = blocker.get(cube)
    while j is not None and j not in seen:
        seen.add(j)
        if j not in blocker:
            return j
        j = blocker.get(j)
    return None


def equivalent(opts: Options, chosen: ArmAction) -> np.ndarray:
    """A mask of the options whose bits equal the chosen option's (the label set: the policy
    cannot tell them apart, and any of them is as good)."""
    k = opts.actions.index(chosen)
    return np.all(opts.features == opts.features[k], axis=1)
