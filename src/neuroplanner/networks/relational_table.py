"""The relational network on the grid as a lookup table: the same decisions, a fraction of the time.

A token's logit in the relational design depends only on its *signature*: its own bits (for a
cube: held, on its goal, on the buffer, hand empty; for a candidate cell: is the buffer, hand
empty) and the set of pair codes present among the cubes it relates to (the relation bits are
max-pooled, so only which codes occur matters, not how often). On the grid a token relates to
at most three cubes (the cube on its goal / standing on it, the cube whose goal it stands on /
it is, the held cube), so the whole network is a table over ``16 x 2^8`` cube signatures and
``4 x 2^8`` cell signatures, filled once from :class:`~neuroplanner.networks.relational.
NumpyRelational` — the same enumeration the certificate
(``relational_certificate.certify``) reasons over.

:meth:`SignatureTable.grid_logits` returns the logits of ``NumpyRelational.grid_logits`` (equal
up to float rounding of the MLPs, far below :data:`~neuroplanner.networks.relational.TIE`)
from integer arithmetic and one gather per token, and it reads who stands where from an
occupancy grid instead of a sorted lookup. The evaluation harness uses it to run the issue's
table (thousands of episodes, up to 128 cubes) in minutes; a test holds its decisions equal
to ``grid_logits``'s.
"""

from __future__ import annotations

import numpy as np

from neuroplanner.data.rearrange import candidate_cells
from neuroplanner.networks.relational import NEG, NumpyRelational

_MASKS = 256  # bit c set when pair code c (1..7) is present


def _pooled(table: np.ndarray) -> np.ndarray:
    """(256, H): for every set of codes (bit mask), the max-pool of ``table`` rows over it,
    starting from 0 as the network's pool does (code 0, "unrelated", pools to 0)."""
    out = np.zeros((_MASKS, table.shape[1]))
    for mask in range(_MASKS):
        for c in range(1, 8):
            if mask >> c & 1:
                np.maximum(out[mask], table[c], out=out[mask])
    return out


class SignatureTable:
    """Every cube and cell logit of a relational network, indexed by signature."""

    def __init__(self, fast: NumpyRelational) -> None:
        pool_cube, pool_cell = _pooled(fast.t_cube), _pooled(fast.t_cand)
        own4 = np.array([[(k >> b) & 1 for b in range(4)] for k in range(16)], np.float64)
        own2 = own4[:4, :2]
        # cube index = own * 256 + mask; own bits (held, on goal, on buffer, hand empty)
        x = np.concatenate(
            [np.repeat(own4, _MASKS, 0), np.tile(pool_cube, (16, 1))], 1
        )  # (4096, 4 + H)
        self.cube = fast.cube(x)[:, 0].copy()
        y = np.concatenate([np.repeat(own2, _MASKS, 0), np.tile(pool_cell, (4, 1))], 1)
        self.cell = fast.cell(y)[:, 0].copy()
        self.done = (fast.done_b, fast.done_w + fast.done_b)  # hand full, hand empty

    def grid_logits(
        self,
        pos: np.ndarray,
        held: np.ndarray,
        goal: np.ndarray,
        buffer: np.ndarray,
        grid: int,
        owner: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """As ``NumpyRelational.grid_logits``: ``pos`` (E, N) cells or -1 while held, ``held``
        (E,), ``goal`` (E, N), ``buffer`` (E,); returns logits (E, N + 1 + M) and the
        candidate cells (E, M). ``owner`` (E, G*G), the cube whose goal each cell is (-1 for
        none), may be passed in when the same tasks are decided many times."""
        e, n = pos.shape
        cells = grid * grid
        r = np.arange(e)[:, None]
        occ = np.full((e, cells + 1), -1, np.int64)  # column ``cells`` stands for "no cell"
        on = pos >= 0
        occ[r, np.where(on, pos, cells)] = np.where(on, np.arange(n)[None], -1)
        occ[:, cells] = -1
        if owner is None:
            owner = goal_owner(goal, grid)
        own_ext = np.concatenate([owner, np.full((e, 1), -1, owner.dtype)], 1)
        h = held[:, None]
        empty = held < 0
        # cube tokens: j on my goal, j whose goal I stand on, the held cube
        idx = np.arange(n)[None]
        a = occ[r, goal]
        b = own_ext[r, np.where(on, pos, cells)]
        mask = _mask(a, b, h, idx)
        own = (idx == h) * 1 + (pos == goal) * 2 + (pos == buffer[:, None]) * 4 + empty[:, None] * 8
        pick = self.cube[own * _MASKS + mask]
        # candidate cells: j standing on c, j whose goal c is, the held cube
        cand = candidate_cells(goal, buffer, grid)
        valid = cand >= 0
        cc = np.where(valid, cand, cells)
        ca, cb = occ[r, cc], own_ext[r, cc]
        cmask = _mask(ca, cb, h, None)
        cown = (cand == buffer[:, None]) * 1 + empty[:, None] * 2
        cell = np.where(valid, self.cell[cown * _MASKS + cmask], NEG)
        done = np.where(empty, self.done[1], self.done[0])[:, None]
        return np.concatenate([pick, done, cell], 1), cand


def _mask(a: np.ndarray, b: np.ndarray, h: np.ndarray, self_idx: np.ndarray | None) -> np.ndarray:
    """The bit mask of pair codes present among the (up to three) related cubes a, b, h."""
    hb = np.broadcast_to(h, a.shape)
    out = np.zeros(a.shape, np.int64)
    for j in (a, b, hb):
        ok = j >= 0
        if self_idx is not None:
            ok &= j != self_idx
        code = (j == a) * 1 + (j == b) * 2 + (j == hb) * 4
        out |= np.where(ok, 1 << code, 0)
    return out & ~1  # code 0 (unrelated) pools to nothing


def goal_owner(goal: np.ndarray, grid: int) -> np.ndarray:
    """(E, G*G): the cube whose goal each cell is, -1 where it is nobody's goal."""
    e, n = goal.shape
    out = np.full((e, grid * grid), -1, np.int64)
    out[np.arange(e)[:, None], goal] = np.arange(n)[None]
    return out
