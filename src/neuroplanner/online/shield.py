"""The safety shield: the one definition of which choices an observation rules out.

The rules are the STRIPS preconditions of :mod:`neuroplanner.world.domain`, as far as the
observation shows them: a Pick needs an empty hand, a Place needs a held cube, and a Place's
target must be a free cell. The shield masks the network's logits with them and takes the most
probable choice left. Every planner calls these functions: the flat planner's batch-1 path and
batch path, and the NPI executor (whose PICK / PLACE calls obey the same hand rule).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def hand_penalty(n_classes: int, picks: Iterable[int], places: Iterable[int]) -> np.ndarray:
    """The hand rule as a table (2, ``n_classes``): row ``g`` is added to the action logits
    when the gripper bit is ``g``. It is 0 where the class is applicable and -inf where it is
    not: ``picks`` need an empty hand (g = 0), ``places`` a held cube (g = 1). A lookup and an
    add, so the batch-1 path pays no more than a hand-written mask, and batches index it by
    their gripper column."""
    table = np.zeros((2, n_classes), np.float32)
    table[1, list(picks)] = -np.inf
    table[0, list(places)] = -np.inf
    return table


def gripper(obs: np.ndarray, n_cubes: int) -> np.ndarray:
    """The gripper bit of compact observations (..., n_obs) as a row index of the table."""
    return (obs[..., 2 * n_cubes] > 0.5).astype(np.intp)


def on_a_cube(cubes: list[float], n_cubes: int, cell: tuple[float, float]) -> bool:
    """Whether ``cell`` holds one of the cubes (``cubes``: the observation's first 2n values;
    a held cube's -1 matches no cell): the scalar form of the test in :func:`place_cells`."""
    return any((cubes[2 * c], cubes[2 * c + 1]) == cell for c in range(n_cubes))


def log_softmax(v: np.ndarray) -> np.ndarray:
    v = v - v.max(-1, keepdims=True)
    return v - np.log(np.exp(v).sum(-1, keepdims=True))


def place_cells(
    arg_x: np.ndarray, arg_y: np.ndarray, obs: np.ndarray, n_cubes: int, grid: int, shield: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Per row the most probable target cell (N, 2) under log p(x) + log p(y), and whether the
    shield moved it: with ``shield`` the cells occupied in ``obs`` are masked out (the joint
    argmax is only formed for rows whose unmasked choice lands on a cube)."""
    raw = np.stack([arg_x[:, :grid].argmax(-1), arg_y[:, :grid].argmax(-1)], -1)
    moved = np.zeros(len(obs), dtype=bool)
    if not shield:
        return raw.astype(np.float32), moved
    cubes = obs[:, : 2 * n_cubes].reshape(len(obs), n_cubes, 2)
    blocked = (cubes == raw[:, None, :]).all(-1).any(-1)  # the choice sits on a cube
    if blocked.any():  # only then is the masked joint argmax needed
        rows = np.flatnonzero(blocked)
        lx, ly = log_softmax(arg_x[rows, :grid]), log_softmax(arg_y[rows, :grid])
        flat = (lx[:, :, None] + ly[:, None, :]).reshape(len(rows), -1)  # (R, G*G)
        for c in range(n_cubes):
            cx, cy = cubes[rows, c, 0].astype(np.int64), cubes[rows, c, 1].astype(np.int64)
            down = cx >= 0  # a held cube (-1) blocks nothing
            flat[np.flatnonzero(down), (cx * grid + cy)[down]] = -np.inf
        best = flat.argmax(-1)
        raw[rows] = np.stack([best // grid, best % grid], -1)
        moved[rows] = True
    return raw.astype(np.float32), moved
