"""What the swap world accepts as an observation: only what some world state can produce.

The planner's ``act`` and ``act_batch`` check every observation by these rules, and
``CubeSwap.reset`` checks its own first observation by them (so a task the env accepts gives
observations the planner accepts).

A CubeSwap observation (the compact row of :mod:`neuroplanner.world.encoding`) is, per cube, its
cell or the "held" marker, then the gripper bit, then the temp cell (shown at t = 0 only). Any
row that no state of the world can produce is refused with a :class:`NeuroplannerError` that
names the rule it breaks, never planned: a network would answer it with a confident action.

Rules (``G`` the grid side; the held marker is (-1, -1) on the grid, (0, 0) in the continuous
domain):

1. every value is a finite number; on the grid every coordinate is an integer in -1..G-1,
   in the continuous domain a coordinate lies in [0, 1] (or is -1 for "no temp cell");
2. the gripper bit is 0 or 1, and it is 1 exactly when one cube shows the held marker
   (continuous: a held cube reads (0, 0), so bit 1 needs a cube there);
3. a cube is at a cell or held: never half of the marker (e.g. (-1, 3)); at most one is held;
4. no two cubes on one cell (continuous: closer than one cell width in both axes);
5. the temp cell is shown whole or not at all; when shown (the first observation of an
   episode) the hand is empty and no cube stands on it.

The dict form and the vector form go through the same rules. :func:`check_row` (one row, plain
Python: the robot loop's hot path) and :func:`check_rows` (a batch, numpy) apply the same rules;
a test holds them equal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from numbers import Real
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import CUBE_NAMES, Pos, State
from neuroplanner.world.encoding import NULL, Encoding

Observation = np.ndarray | Sequence[float] | Mapping[str, Any]


def to_row(enc: Encoding, observation: Observation) -> np.ndarray:
    """The compact row (float32) of a vector or a dict observation, checked by the rules."""
    return checked_row(enc, observation)[0]


def checked_row(enc: Encoding, observation: Observation) -> tuple[np.ndarray, list[float]]:
    """:func:`to_row`, and the row's values as a list (the hot path reads them again)."""
    if isinstance(observation, Mapping):
        row = dict_row(enc, observation)
    else:
        row = vector_row(enc, observation)
    v = row.tolist()
    if not (enc.n_cubes == 2 and not enc.domain.continuous and _plain_ok(v, enc.domain.grid)):
        problem = row_problem(enc, v)
        if problem is not None:
            raise NeuroplannerError(f"impossible observation {_fmt(row)}: {problem}")
    return row, v


def vector_row(enc: Encoding, observation: object) -> np.ndarray:
    """A sequence of ``enc.n_obs`` real numbers as float32; anything else is refused."""
    if (
        type(observation) is np.ndarray
        and observation.dtype == np.float32
        and observation.shape == (enc.n_obs,)
    ):
        return observation  # what env.reset and env.step return: nothing to convert
    if isinstance(observation, str | bytes) or not hasattr(observation, "__len__"):
        raise NeuroplannerError(
            f"an observation is a vector of {enc.n_obs} numbers or a dict, got "
            f"{type(observation).__name__}"
        )
    if not isinstance(observation, np.ndarray) and any(
        isinstance(v, bool | np.bool_)
        for v in observation  # type: ignore[attr-defined]
    ):
        raise NeuroplannerError(
            f"an observation is a vector of {enc.n_obs} numbers: True/False are not numbers"
        )
    try:
        arr = np.asarray(observation)
        if arr.dtype.kind not in "iuf":
            raise TypeError(f"values of type {arr.dtype}")
        wide = arr.astype(np.float64)
        with np.errstate(over="ignore"):
            row = wide.astype(np.float32)
        if not np.array_equal(np.isfinite(wide), np.isfinite(row)):
            raise ValueError("a value is too large for float32")
    except (TypeError, ValueError, OverflowError) as e:
        raise NeuroplannerError(f"an observation is a vector of {enc.n_obs} numbers: {e}") from None
    if row.shape != (enc.n_obs,):
        raise NeuroplannerError(f"observation of shape {row.shape}, expected ({enc.n_obs},)")
    return row


def dict_row(enc: Encoding, d: Mapping[str, Any]) -> np.ndarray:
    """``{"A": (3, 4), "B": None, "held": "B", "temp": (0, 9)}`` as a compact row."""
    n = enc.n_cubes
    names = CUBE_NAMES[:n]
    unknown = set(d) - set(names) - {"held", "temp"}
    if unknown:
        raise NeuroplannerError(
            f"unknown observation keys {sorted(map(str, unknown))}: use {list(names)}, held, temp"
        )
    held = d.get("held")
    if held is not None and (not isinstance(held, str) or held not in names):
        raise NeuroplannerError(f"held must be one of {list(names)} or None, got {held!r}")
    positions: list[Pos | None] = []
    for c in names:
        if c not in d:
            raise NeuroplannerError(f"observation lacks cube {c}")
        p = d[c]
        if (p is None) != (held == c):
            raise NeuroplannerError(f"cube {c} must have no position exactly when it is held")
        positions.append(None if p is None else _cell(enc, p, f"cube {c}"))
    temp = d.get("temp")
    temp = None if temp is None else _cell(enc, temp, "temp")
    held_i = None if held is None else names.index(held)
    return enc.compact_obs(State(tuple(positions), held_i), temp)


def _cell(enc: Encoding, p: object, what: str) -> Pos:
    """Two finite real numbers (not bools, not strings) naming a place on the table."""
    ok = (
        isinstance(p, Sequence | np.ndarray)
        and not isinstance(p, str | bytes)
        and len(p) == 2
        and all(isinstance(v, Real) and not isinstance(v, bool) for v in p)
    )
    if not ok:
        raise NeuroplannerError(f"{what} must be a pair of numbers (x, y), got {p!r}")
    x, y = float(p[0]), float(p[1])  # type: ignore[index]
    if not (math.isfinite(x) and math.isfinite(y)):
        raise NeuroplannerError(f"{what} must be finite, got {p!r}")
    if not enc.domain.in_bounds((x, y)):
        g = enc.domain.grid
        table = "the table [0, 1]" if enc.domain.continuous else f"the {g}x{g} grid"
        raise NeuroplannerError(f"{what} at {p!r} is not on {table} (a held cube is None)")
    return (x, y)


# --- the rules, one row ---------------------------------------------------------------------------
def check_row(enc: Encoding, row: np.ndarray) -> None:
    """Raise :class:`NeuroplannerError` unless some world state produces ``row``."""
    problem = row_problem(enc, row.tolist())
    if problem is not None:
        raise NeuroplannerError(f"impossible observation {_fmt(row)}: {problem}")


def _plain_ok(v: list[float], g: int) -> bool:
    """A fast yes for the rules on a two-cube grid row (False: ask :func:`row_problem`, which
    names the rule). The robot loop's hot path: a few comparisons, no allocation."""
    ax, ay, bx, by, grip, tx, ty = v
    if grip == 0.0:
        if not (0 <= ax < g and 0 <= ay < g and 0 <= bx < g and 0 <= by < g) or (
            ax == bx and ay == by
        ):
            return False
        if not (ax == int(ax) and ay == int(ay) and bx == int(bx) and by == int(by)):
            return False
    elif grip == 1.0:
        held_a = ax == -1.0 and ay == -1.0
        cx, cy = (bx, by) if held_a else (ax, ay)
        if not (held_a or (bx == -1.0 and by == -1.0)):
            return False
        if not (0 <= cx < g and 0 <= cy < g and cx == int(cx) and cy == int(cy)):
            return False
        return tx == -1.0 and ty == -1.0
    else:
        return False
    if tx == -1.0 and ty == -1.0:
        return True
    return (
        0 <= tx < g
        and 0 <= ty < g
        and tx == int(tx)
        and ty == int(ty)
        and not (tx == ax and ty == ay)
        and not (tx == bx and ty == by)
    )


def row_problem(enc: Encoding, v: list[float]) -> str | None:
    """The first rule ``v`` breaks, in words, or None."""
    n, dom = enc.n_cubes, enc.domain
    g, cont = dom.grid, dom.continuous
    for x in v:
        if not math.isfinite(x):
            return "values must be finite numbers"
    grip = v[2 * n]
    if grip != 0.0 and grip != 1.0:
        return "the gripper bit must be 0 or 1"
    cells = [(v[2 * c], v[2 * c + 1]) for c in range(n)]
    temp = (v[2 * n + 1], v[2 * n + 2])
    for x in (*[a for c in cells for a in c], *temp):
        if cont:
            if not (0.0 <= x <= 1.0 or x == NULL):
                return "a coordinate is outside the table [0, 1]"
        elif x != int(x) or not -1 <= x < g:
            return f"a cell is not on the {g}x{g} grid"
    marker = (enc.held_marker(),) * 2
    held = [c for c in range(n) if cells[c] == marker]
    for c in range(n):
        if (NULL in cells[c] and cells[c] != (NULL, NULL)) or (cont and cells[c] == (NULL, NULL)):
            return f"cube {CUBE_NAMES[c]} is neither on a cell nor held"
    if cont:  # a held cube reads (0, 0): bit 1 needs such a cube; bit 0 means it is on the table
        if grip == 1.0 and not held:
            return "the gripper bit says a cube is held, but no cube shows the held marker"
        held = held[:1] if grip == 1.0 else []
    else:
        if len(held) > 1:
            return "more than one cube is held"
        if (grip == 1.0) != bool(held):
            return (
                "the gripper bit says a cube is held, but every cube is on the table"
                if grip == 1.0
                else "a cube is missing from the table, but the gripper bit says the hand is empty"
            )
    down = [cells[c] for c in range(n) if c not in held]
    for i in range(len(down)):
        for j in range(i + 1, len(down)):
            if dom.collide(down[i], down[j]):
                return "two cubes stand on one cell"
    if (temp[0] == NULL) != (temp[1] == NULL):
        return "the temp cell is shown only in part"
    if temp[0] != NULL:
        if held:
            return "the temp cell is shown (the first observation) while a cube is held"
        if any(dom.collide(temp, c) for c in down):
            return "a cube stands on the temp cell of the first observation"
    return None


# --- the rules, a batch ---------------------------------------------------------------------------
def check_rows(enc: Encoding, obs: np.ndarray) -> None:
    """:func:`check_row` for every row of ``obs`` (N, n_obs): the first bad row is named."""
    bad = bad_rows(enc, obs)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        problem = row_problem(enc, obs[i].tolist())
        raise NeuroplannerError(f"impossible observation in row {i} {_fmt(obs[i])}: {problem}")


def bad_rows(enc: Encoding, obs: np.ndarray) -> np.ndarray:
    """(N,) bool: the rows :func:`row_problem` refuses, computed with numpy."""
    n, dom = enc.n_cubes, enc.domain
    g, cont = dom.grid, dom.continuous
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(obs).all(1)
        o = np.where(bad[:, None], 0.0, obs).astype(np.float64)
        grip = o[:, 2 * n]
        bad |= (grip != 0.0) & (grip != 1.0)
        cells = o[:, : 2 * n].reshape(len(o), n, 2)
        temp = o[:, 2 * n + 1 :]
        coords = np.concatenate([o[:, : 2 * n], temp], 1)
        if cont:
            bad |= (~(((coords >= 0) & (coords <= 1)) | (coords == NULL))).any(1)
        else:
            bad |= ((coords != np.floor(coords)) | (coords < -1) | (coords >= g)).any(1)
        marker = enc.held_marker()
        is_marker = (cells == marker).all(-1)  # (N, n)
        has_null = (cells == NULL).any(-1)
        bad |= (has_null & ~(cells == NULL).all(-1)).any(1)
        if cont:
            bad |= has_null.any(1)
            bad |= (grip == 1.0) & ~is_marker.any(1)
            first = np.argmax(is_marker, 1)
            held = is_marker & (np.arange(n)[None] == first[:, None]) & (grip == 1.0)[:, None]
        else:
            bad |= is_marker.sum(1) > 1
            bad |= (grip == 1.0) != is_marker.any(1)
            held = is_marker
        for i in range(n):
            for j in range(i + 1, n):
                both = ~held[:, i] & ~held[:, j]
                bad |= both & _collide(dom, cells[:, i], cells[:, j])
        t_null = temp == NULL
        bad |= t_null[:, 0] != t_null[:, 1]
        shown = ~t_null[:, 0]
        bad |= shown & held.any(1)
        for c in range(n):
            bad |= shown & ~held[:, c] & _collide(dom, temp, cells[:, c])
    return bad


def _collide(dom, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if dom.continuous:
        return (np.abs(a - b) < dom.cell_width).all(-1)
    return (a == b).all(-1)


def _fmt(row: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in np.asarray(row).tolist()) + ")"
