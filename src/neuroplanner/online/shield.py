"""The safety shield's logit masking, shared by the flat and the hierarchical planners."""

from __future__ import annotations

import numpy as np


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
