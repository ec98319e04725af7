"""Object-centric rearrangement planners: nothing in them is sized by N (cubes) or G (grid).

Inputs are the arrays of ``data/rearrange.py``: per cube its position (NaN while held), its
goal, whether it is held; the buffer; the candidate cells a Place may point at. Outputs are one
logit per ``[Pick cube 0..N-1, Done, Place candidate 0..M-1]``; the decision is the argmax.

``relational`` (the shipped design). Inside the model, every pair of objects is compared with
the domain's own "same place" test (equal cells on the grid, overlap in the continuous domain)
— coordinates never enter as numbers, so no grid size or offset range is ever learned:

- cube ``i`` and cube ``j``: 3 bits ``[j stands on i's goal, i stands on j's goal, j held]``;
- candidate cell ``c`` and cube ``j``: 3 bits ``[j stands on c, c is j's goal, j held]``.

A shared MLP ``phi`` without biases maps each pair's bits to a vector (so the all-zero pair,
"unrelated", maps to exactly 0) and the vectors are max-pooled over ``j``: a token sees which
relations exist, not how many cubes there are. The expert's rule (``world/rearrange.py``) is
expressible exactly: Pick a misplaced cube whose goal is free (a chain head) before one whose
goal is taken (then all are in cycles), Done (a learned score of the hand bit, competing with
the cube tokens) when no cube is misplaced; Place on the held cube's goal if free, else on a
free cell that is no cube's goal (the buffer first). Since each relation can hold for at most
one ``j`` (cells hold one cube, goals are distinct), the pooled vector takes one of a handful of
values, all of which occur with N <= 4 — which is why a model trained on N <= 4 decides the same
way at N = 128. Because ``phi`` sees only 3 bits, it is evaluated as an 8-row table and pooling
is a max over the codes present: the numpy path (:class:`NumpyRelational`) does exactly that.

``deepset`` (the comparison design): each token sees only its own relations (on its goal, on
the buffer, held), its goal and the buffer as offsets in cells, and a max-pool of all cube
embeddings — a set function with no pairwise comparisons, so it cannot tell a free goal from a
taken one. It is kept for the comparison table, and falls short.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from neuroplanner.errors import NeuroplannerError

DESIGNS = ("relational", "deepset")
NEG = -1e9  # logit of an output that does not exist (padding, a cell off the table)
CODES = torch.tensor([[(k >> b) & 1 for b in range(3)] for k in range(8)], dtype=torch.float32)


@dataclass(frozen=True)
class RelConfig:
    """The architecture; saved beside the weights."""

    design: str = "relational"
    """relational (pairwise relations, max-pooled) | deepset (no pairwise relations)"""
    hidden: int = 32
    """width of every hidden layer"""

    def __post_init__(self) -> None:
        if self.design not in DESIGNS:
            raise NeuroplannerError(f"unknown design {self.design!r}: use one of {DESIGNS}")
        if self.hidden < 1:
            raise NeuroplannerError("hidden must be at least 1")

    def to_dict(self) -> dict:
        return asdict(self)


def _mlp(n_in: int, hidden: int, n_out: int, bias: bool = True) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(n_in, hidden, bias=bias),
        nn.ReLU(),
        nn.Linear(hidden, hidden, bias=bias),
        nn.ReLU(),
        nn.Linear(hidden, n_out, bias=bias),
    )


def near(a: torch.Tensor, b: torch.Tensor, tol: torch.Tensor) -> torch.Tensor:
    """Same place (NaN, the held cube's position, is nowhere): ``|a - b| < tol`` in both axes."""
    return ((a - b).abs() < tol).all(-1)


class RearrangeNet(nn.Module):
    """``forward(batch) -> (logits, loss)``; ``loss`` is None without ``batch['label']``."""

    def __init__(self, cfg: RelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        h = cfg.hidden
        if cfg.design == "relational":
            self.phi_cube = _mlp(3, h, h, bias=False)
            self.phi_cand = _mlp(3, h, h, bias=False)
            self.cube = _mlp(4 + h, h, 1)
            self.cell = _mlp(2 + h, h, 1)
        else:
            self.embed = _mlp(8, h, h)
            self.cube = _mlp(8 + h, h, 1)
            self.cell = _mlp(6 + h, h, 1)
        self.done = nn.Linear(1, 1)  # Done's score: a function of the hand bit only

    def forward(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self.cfg.design == "relational":
            pick, cell = self._relational(batch)
        else:
            pick, cell = self._deepset(batch)
        empty = 1.0 - batch["held"].max(-1, keepdim=True).values  # (B, 1)
        done = self.done(empty)  # (B, 1)
        pick = pick.masked_fill(~batch["cube_valid"], NEG)
        cell = cell.masked_fill(~batch["cand_valid"], NEG)
        logits = torch.cat([pick, done, cell], -1)  # (B, N + 1 + M)
        loss = None
        if "label" in batch:
            # the log-probability of the *set* of optimal outputs: ties are not noise
            right = logits.masked_fill(~batch["label"], NEG).logsumexp(-1)
            loss = (logits.logsumexp(-1) - right).mean()
        return logits, loss

    # --- relational ----------------------------------------------------------------------------
    def _relational(self, x: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        pos, goal, held, cand = x["pos"], x["goal"], x["held"], x["cand"]
        tol = x["tol"][:, None, None, None]
        valid = x["cube_valid"]
        n = pos.shape[1]
        empty = 1.0 - held.max(-1, keepdim=True).values  # (B, 1)
        hj = held[:, None, :] > 0.5  # (B, 1, N): j held
        # cube i vs cube j
        on_mine = near(goal[:, :, None], pos[:, None, :], tol)  # (B, N, N) j stands on i's goal
        on_theirs = near(pos[:, :, None], goal[:, None, :], tol)  # i stands on j's goal
        code = on_mine.long() + 2 * on_theirs.long() + 4 * hj.long()
        eye = torch.eye(n, dtype=torch.bool, device=pos.device)
        pair_ok = valid[:, :, None] & valid[:, None, :] & ~eye
        m_cube = _pool(code, pair_ok, self.phi_cube(CODES))  # (B, N, H)
        own = torch.stack(
            [
                held,
                near(pos, goal, tol[..., 0]).float(),
                near(pos, x["buffer"][:, None], tol[..., 0]).float(),
                empty.expand_as(held),
            ],
            -1,
        )
        pick = self.cube(torch.cat([own, m_cube], -1))[..., 0]  # (B, N)
        # candidate cell c vs cube j
        stands = near(cand[:, :, None], pos[:, None, :], tol)  # (B, M, N)
        is_goal = near(cand[:, :, None], goal[:, None, :], tol)
        code_c = stands.long() + 2 * is_goal.long() + 4 * hj.long()
        cell_ok = x["cand_valid"][:, :, None] & valid[:, None, :]
        m_cell = _pool(code_c, cell_ok, self.phi_cand(CODES))  # (B, M, H)
        own_c = torch.stack(
            [
                near(cand, x["buffer"][:, None], tol[..., 0]).float(),
                empty.expand(-1, cand.shape[1]),
            ],
            -1,
        )
        cell = self.cell(torch.cat([own_c, m_cell], -1))[..., 0]  # (B, M)
        return pick, cell

    # --- deep set ------------------------------------------------------------------------------
    def _deepset(self, x: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        pos, goal, held, cand, buf = x["pos"], x["goal"], x["held"], x["cand"], x["buffer"]
        tol = x["tol"][:, None]
        valid = x["cube_valid"]
        n = pos.shape[1]
        unit = 2 * tol[..., None]  # one cell: 1 on the grid, the cell width when continuous
        empty = 1.0 - held.max(-1, keepdim=True).values
        to_goal = torch.nan_to_num((goal - pos) / unit).clamp(-4, 4)
        to_buf = torch.nan_to_num((buf[:, None] - pos) / unit).clamp(-4, 4)
        own = torch.cat(
            [
                torch.stack(
                    [
                        held,
                        near(pos, goal, tol).float(),
                        near(pos, buf[:, None], tol).float(),
                        empty.expand_as(held),
                    ],
                    -1,
                ),
                to_goal,
                to_buf,
            ],
            -1,
        )  # (B, N, 8)
        e = self.embed(own).masked_fill(~valid[..., None], NEG)
        ctx = e.max(1).values  # (B, H): the set, pooled
        pick = self.cube(torch.cat([own, ctx[:, None].expand(-1, n, -1)], -1))[..., 0]
        m = cand.shape[1]
        kind = torch.zeros(cand.shape[0], m, 3, device=pos.device)
        kind[:, :n, 0] = 1.0
        kind[:, n, 1] = 1.0
        kind[:, n + 1 :, 2] = 1.0
        goal_of_held = torch.zeros(cand.shape[0], m, device=pos.device)
        goal_of_held[:, :n] = held  # candidate k is cube k's goal
        own_c = torch.cat(
            [
                torch.stack(
                    [near(cand, buf[:, None], tol).float(), empty.expand(-1, m), goal_of_held], -1
                ),
                kind,
            ],
            -1,
        )  # (B, M, 6)
        cell = self.cell(torch.cat([own_c, ctx[:, None].expand(-1, m, -1)], -1))[..., 0]
        return pick, cell


def _pool(code: torch.Tensor, ok: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """Max over ``j`` of ``phi(bits_ij)``: a max over the codes present (table[0] is 0)."""
    present = torch.zeros(*code.shape[:2], 8, dtype=table.dtype, device=code.device)
    present.scatter_(2, torch.where(ok, code, 0), 1.0)
    present[..., 0] = 0.0  # "unrelated" (and every masked pair) pools to 0
    return (present[..., None] * table).amax(2)  # (B, R, H)


# --- numpy inference ---------------------------------------------------------------------------
class NumpyRelational:
    """The relational design in numpy for fast batch-1 decisions (a test holds it equal to
    :class:`RearrangeNet`). ``phi`` is precomputed as two 8-row tables."""

    def __init__(self, net: RearrangeNet) -> None:
        if net.cfg.design != "relational":
            raise NeuroplannerError("the numpy path implements the relational design only")
        with torch.no_grad():
            self.t_cube = net.phi_cube(CODES).double().numpy()  # (8, H)
            self.t_cand = net.phi_cand(CODES).double().numpy()
        self.cube = _np_mlp(net.cube)
        self.cell = _np_mlp(net.cell)
        self.done_w = float(net.done.weight.detach()[0, 0])
        self.done_b = float(net.done.bias.detach()[0])

    def logits(
        self,
        pos: np.ndarray,
        held: np.ndarray,
        goal: np.ndarray,
        buffer: np.ndarray,
        cand: np.ndarray,
        cand_valid: np.ndarray,
        tol: float,
    ) -> np.ndarray:
        """One episode's logits ``[Pick 0..N-1, Done, Place cand 0..M-1]`` (N, M from input)."""
        n = len(pos)
        with np.errstate(invalid="ignore"):
            d = np.abs(goal[:, None, :] - pos[None, :, :]) < tol  # (N, N, 2)
            on_mine = d[..., 0] & d[..., 1]  # j stands on i's goal
            on_theirs = on_mine.T  # i stands on j's goal
            hb = held > 0.5
            code = on_mine + 2 * on_theirs + 4 * hb[None, :]
            np.fill_diagonal(code, 0)
            e = np.abs(cand[:, None, :] - pos[None, :, :]) < tol
            stands = e[..., 0] & e[..., 1]  # (M, N)
            g = np.abs(cand[:, None, :] - goal[None, :, :]) < tol
            code_c = stands + 2 * (g[..., 0] & g[..., 1]) + 4 * hb[None, :]
            own_goal = (np.abs(pos - goal) < tol).all(-1)
            own_buf = (np.abs(pos - buffer) < tol).all(-1)
            cand_buf = (np.abs(cand - buffer) < tol).all(-1)
        empty = 0.0 if hb.any() else 1.0
        m_cube = _np_pool(code, self.t_cube)
        own = np.stack([held, own_goal, own_buf, np.full(n, empty)], -1)
        pick = self.cube(np.concatenate([own, m_cube], -1))[:, 0]
        m_cell = _np_pool(code_c, self.t_cand)
        own_c = np.stack([cand_buf, np.full(len(cand), empty)], -1)
        cell = self.cell(np.concatenate([own_c, m_cell], -1))[:, 0]
        cell = np.where(cand_valid, cell, NEG)
        return np.concatenate([pick, [self.done_w * empty + self.done_b], cell])


def _np_pool(code: np.ndarray, table: np.ndarray) -> np.ndarray:
    present = np.zeros((code.shape[0], 8))
    rows = np.broadcast_to(np.arange(code.shape[0])[:, None], code.shape)
    present[rows.ravel(), code.ravel()] = 1.0
    present[:, 0] = 0.0  # "unrelated" pools to 0, as table[0] is 0
    return (present[:, :, None] * table[None]).max(1)


def _np_mlp(seq: nn.Sequential) -> Callable[[np.ndarray], np.ndarray]:
    layers = [m for m in seq if isinstance(m, nn.Linear)]
    ws = [m.weight.detach().double().numpy().T.copy() for m in layers]
    bs = [m.bias.detach().double().numpy().copy() for m in layers]

    def run(x: np.ndarray) -> np.ndarray:
        for k, (w, b) in enumerate(zip(ws, bs, strict=True)):
            x = x @ w + b
            if k < len(ws) - 1:
                np.maximum(x, 0.0, out=x)
        return x

    return run
