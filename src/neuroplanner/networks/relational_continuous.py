"""The relational planner for the continuous domain: two relations per pair, not one.

On the grid one "same cell" test says both that a cube is on a goal and that it blocks it. In
[0,1]^2 those differ: a cube is *on its goal* within ``TOLERANCE * w`` (Chebyshev), and it
*blocks* a point (a goal, a place target) when it collides with it, closer than ``w`` in both
axes. A cube may sit within tolerance of its own goal and still block a neighbour's, block two
goals at once, or block its own goal without being on it. So every pair gets more bits, all
computed here from raw positions and the spec kept at reset (nothing from the environment):

- cube ``i`` vs cube ``j``: ``[j blocks i's goal, i blocks j's goal, j held, j on its goal]``;
- candidate point ``c`` vs cube ``j``: ``[j blocks c, c blocks j's goal, c is on j's goal
  (within tolerance), j held, j on its goal]``.

As in :mod:`neuroplanner.networks.relational`, a bias-free MLP ``phi`` maps each pair's bits to
a vector (so "unrelated" is exactly 0), evaluated as a table of 16 (cubes) or 32 (candidates)
rows, max-pooled over ``j``; a token MLP reads its own bits and the pooled vector and gives one
logit; Done's logit is a function of the hand bit. Outputs ``[Pick 0..N-1, Done, Place
candidate 0..M-1]``, argmax with ties to the lowest index. Nothing is sized by N; coordinates
enter only through the comparisons, which run in float64 (the environment's own arithmetic).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.relational import NEG, NumpyHeads, _mlp
from neuroplanner.world.rearrange import TOLERANCE

DESIGN = "continuous"
CUBE_BITS, CAND_BITS = 4, 5
CUBE_OWN, CAND_OWN = 5, 2


def _codes(bits: int) -> torch.Tensor:
    return torch.tensor([[(k >> b) & 1 for b in range(bits)] for k in range(2**bits)]).float()


@dataclass(frozen=True)
class ContConfig:
    """The continuous relational architecture; saved beside the weights."""

    design: str = DESIGN
    hidden: int = 32
    """width of every hidden layer"""

    def __post_init__(self) -> None:
        if self.design != DESIGN:
            raise NeuroplannerError(f"ContConfig is the {DESIGN!r} design, got {self.design!r}")
        if self.hidden < 1:
            raise NeuroplannerError("hidden must be at least 1")

    def to_dict(self) -> dict:
        return asdict(self)


def _near(a: torch.Tensor, b: torch.Tensor, tol: torch.Tensor) -> torch.Tensor:
    return ((a - b).abs() < tol).all(-1)


def _within(a: torch.Tensor, b: torch.Tensor, tol: torch.Tensor) -> torch.Tensor:
    return ((a - b).abs() <= tol).all(-1)


class ContinuousNet(nn.Module):
    """``forward(batch) -> (logits, loss)`` on :func:`~neuroplanner.data.rearrange_continuous.
    cpack` arrays (coordinates float64, ``tol`` the cell width)."""

    cube_codes: torch.Tensor  # every pair code's bits (buffers, rebuilt, not saved)
    cand_codes: torch.Tensor

    def __init__(self, cfg: ContConfig) -> None:
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden
        self.phi_cube = _mlp(CUBE_BITS, h, h, bias=False)
        self.phi_cand = _mlp(CAND_BITS, h, h, bias=False)
        self.cube = _mlp(CUBE_OWN + h, h, 1)
        self.cell = _mlp(CAND_OWN + h, h, 1)
        self.done = nn.Linear(1, 1)
        self.register_buffer("cube_codes", _codes(CUBE_BITS), persistent=False)
        self.register_buffer("cand_codes", _codes(CAND_BITS), persistent=False)

    def forward(self, x: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor | None]:
        pos, goal, held, cand, buf = x["pos"], x["goal"], x["held"], x["cand"], x["buffer"]
        w = x["tol"][:, None, None, None]  # (B, 1, 1, 1) the cell width
        tg = TOLERANCE * w
        valid = x["cube_valid"]
        n = pos.shape[1]
        empty = 1.0 - held.max(-1, keepdim=True).values  # (B, 1)
        hj = held[:, None, :] > 0.5  # (B, 1, N)
        on_goal = _within(pos, goal, tg[..., 0])  # (B, N)
        gj = on_goal[:, None, :]
        # cube i vs cube j
        blocks_mine = _near(goal[:, :, None], pos[:, None, :], w)  # (B, N, N) j blocks i's goal
        blocks_theirs = _near(pos[:, :, None], goal[:, None, :], w)  # i blocks j's goal
        code = blocks_mine.long() + 2 * blocks_theirs.long() + 4 * hj.long() + 8 * gj.long()
        eye = torch.eye(n, dtype=torch.bool, device=pos.device)
        ok = valid[:, :, None] & valid[:, None, :] & ~eye
        m_cube = _pool(code, ok, self.phi_cube(self.cube_codes))  # (B, N, H)
        own = torch.stack(
            [
                held,
                on_goal.float(),
                _near(pos, goal, w[..., 0]).float(),  # overlapping its own goal
                _near(pos, buf[:, None], w[..., 0]).float(),  # on (blocking) the buffer
                empty.expand_as(held),
            ],
            -1,
        ).float()
        pick = self.cube(torch.cat([own, m_cube], -1))[..., 0]
        # candidate point c vs cube j
        stands = _near(cand[:, :, None], pos[:, None, :], w)  # (B, M, N) j blocks c
        blocks_goal = _near(cand[:, :, None], goal[:, None, :], w)  # c blocks j's goal
        on_their = _within(cand[:, :, None], goal[:, None, :], tg)  # c is on j's goal
        code_c = (
            stands.long()
            + 2 * blocks_goal.long()
            + 4 * on_their.long()
            + 8 * hj.long()
            + 16 * gj.long()
        )
        ok_c = x["cand_valid"][:, :, None] & valid[:, None, :]
        m_cell = _pool(code_c, ok_c, self.phi_cand(self.cand_codes))
        own_c = torch.stack(
            [
                _within(cand, buf[:, None], tg[..., 0]).float(),
                empty.expand(-1, cand.shape[1]).float(),
            ],
            -1,
        )
        cell = self.cell(torch.cat([own_c, m_cell], -1))[..., 0]
        done = self.done(empty.float())
        pick = pick.masked_fill(~valid, NEG)
        cell = cell.masked_fill(~x["cand_valid"], NEG)
        logits = torch.cat([pick, done, cell], -1)
        loss = None
        if "label" in x:
            right = logits.masked_fill(~x["label"], NEG).logsumexp(-1)
            loss = (logits.logsumexp(-1) - right).mean()
        return logits, loss


def _pool(code: torch.Tensor, ok: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """``max(0, max over related j of phi(bits_ij))``: a lookup of the ``phi`` table by code
    (table[0], "unrelated", is 0 since ``phi`` has no biases), masked pairs counting as 0."""
    vals = table[torch.where(ok, code, 0)]  # (B, R, N, H)
    return vals.amax(2).clamp_min(0.0) if vals.shape[2] else vals.sum(2)


# --- numpy inference ---------------------------------------------------------------------------
class NumpyContinuous(NumpyHeads):
    """:class:`ContinuousNet` in numpy for batch-1 decisions (a test holds them equal);
    ``phi`` as a 16-row (cube pairs) and a 32-row (candidate pairs) table."""

    def __init__(self, net: ContinuousNet) -> None:
        super().__init__(net, net.cube_codes, net.cand_codes)
        self._mlps: tuple[Callable[[np.ndarray], np.ndarray], ...] = (self.cube, self.cell)

    def logits(
        self,
        pos: np.ndarray,
        held: np.ndarray,
        goal: np.ndarray,
        buffer: np.ndarray,
        cand: np.ndarray,
        cand_valid: np.ndarray,
        w: float,
    ) -> np.ndarray:
        """One episode's logits ``[Pick 0..N-1, Done, Place cand 0..M-1]`` (float64)."""
        n = len(pos)
        tg = TOLERANCE * w
        with np.errstate(invalid="ignore"):
            d = np.abs(goal[:, None, :] - pos[None, :, :])  # (N, N, 2) goal_i vs pos_j
            blocks_mine = (d < w).all(-1)
            on_goal = (np.abs(pos - goal) <= tg).all(-1)
            hb = held > 0.5
            code = (
                blocks_mine + 2 * blocks_mine.T + 4 * hb[None, :] + 8 * on_goal[None, :]
            ).astype(np.int64)
            np.fill_diagonal(code, 0)
            dcx = np.abs(cand[:, None, 0] - pos[None, :, 0])  # (M, N) per axis: cheaper
            dcy = np.abs(cand[:, None, 1] - pos[None, :, 1])
            dgx = np.abs(cand[:, None, 0] - goal[None, :, 0])
            dgy = np.abs(cand[:, None, 1] - goal[None, :, 1])
            code_c = (
                ((dcx < w) & (dcy < w))
                + 2 * ((dgx < w) & (dgy < w))
                + 4 * ((dgx <= tg) & (dgy <= tg))
                + 8 * hb[None, :]
                + 16 * on_goal[None, :]
            ).astype(np.int64)
            own_overlap = (np.abs(pos - goal) < w).all(-1)
            own_buf = (np.abs(pos - buffer) < w).all(-1)
            cand_buf = (np.abs(cand - buffer) <= tg).all(-1)
        empty = 0.0 if hb.any() else 1.0
        own = np.stack([held, on_goal, own_overlap, own_buf, np.full(n, empty)], -1)
        pick = self.cube(np.concatenate([own, _np_pool(code, self.t_cube)], -1))[:, 0]
        cell = self._cells(code_c, cand_buf, empty)
        cell = np.where(cand_valid, cell, NEG)
        return np.concatenate([pick, [self.done_w * empty + self.done_b], cell])

    def _cells(self, code_c: np.ndarray, cand_buf: np.ndarray, empty: float) -> np.ndarray:
        """Candidate logits, computed once per distinct signature: a candidate's logit is a
        function of its own bits and the *set* of codes present, and most of the lattice's
        points relate to no cube at all, so a few dozen MLP rows stand for ~400 points."""
        if code_c.shape[1] == 0:
            mask = np.zeros(len(code_c), np.int64)
        else:
            mask = np.bitwise_or.reduce(np.left_shift(1, code_c), axis=1) & ~1  # codes present
        key = mask * 2 + cand_buf.astype(np.int64)
        uniq, inv = np.unique(key, return_inverse=True)
        present = (uniq[:, None] >> 1 >> np.arange(self.t_cand.shape[0])[None, :]) & 1  # (U, 32)
        pooled = (present[:, :, None] * self.t_cand[None]).max(1)  # absent codes count as 0
        own_c = np.stack([(uniq & 1).astype(np.float64), np.full(len(uniq), empty)], -1)
        return self.cell(np.concatenate([own_c, pooled], -1))[:, 0][inv.reshape(-1)]


def _np_pool(code: np.ndarray, table: np.ndarray) -> np.ndarray:
    """The numpy twin of :func:`_pool` (code 0, unrelated, looks up the zero row)."""
    if code.shape[1] == 0:
        return np.zeros((code.shape[0], table.shape[1]))
    return np.maximum(table[code].max(1), 0.0)
