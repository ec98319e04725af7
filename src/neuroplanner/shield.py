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
    shield moved it: with ``shield`` the cells occupied in ``obs`` are masked out."""
    lx, ly = log_softmax(arg_x[:, :grid]), log_softmax(arg_y[:, :grid])
    flat = (lx[:, :, None] + ly[:, None, :]).reshape(len(obs), -1)  # (N, G*G)
    raw = flat.argmax(-1)
    best = raw
    if shield:
        rows = np.arange(len(obs))
        for c in range(n_cubes):
            cx, cy = obs[:, 2 * c].astype(np.int64), obs[:, 2 * c + 1].astype(np.int64)
            down = cx >= 0  # a held cube (-1) blocks nothing
            flat[rows[down], (cx * grid + cy)[down]] = -np.inf
        best = flat.argmax(-1)
    return np.stack([best // grid, best % grid], -1).astype(np.float32), best != raw
