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
from typing import Protocol

import numpy as np
import torch
from torch import nn

from neuroplanner.data.rearrange import candidate_cells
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

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor | None]:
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
        tol = x["tol"][:, None, None]  # (B, 1, 1) against (B, N, 2)
        valid = x["cube_valid"]
        n = pos.shape[1]
        unit = 2 * tol  # one cell: 1 on the grid, the cell width when continuous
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


TIE = 1e-4  # outputs within this of the best are ties (equal signatures, float noise apart)


def first_best(logits: np.ndarray) -> np.ndarray:
    """Per row the first output within :data:`TIE` of the best: ties between equal signatures
    (two chain heads, say) go to the lowest index on every path, float32 or float64."""
    return (logits >= logits.max(-1, keepdims=True) - TIE).argmax(-1)


# --- numpy inference ---------------------------------------------------------------------------
class Heads(Protocol):
    """The modules every relational design has: ``phi`` per pair kind, a scorer per token
    kind, and Done's score of the hand bit (:class:`RearrangeNet`, ``ContinuousNet``)."""

    phi_cube: nn.Sequential
    phi_cand: nn.Sequential
    cube: nn.Sequential
    cell: nn.Sequential
    done: nn.Linear


class NumpyHeads:
    """What the numpy twins of the relational designs share: ``phi`` sees only a few bits, so
    it is evaluated once per code as a table (float64, like the rest of the numpy path); the
    token scorers as numpy MLPs; Done's affine score of the hand bit."""

    def __init__(self, net: Heads, cube_codes: torch.Tensor, cand_codes: torch.Tensor) -> None:
        with torch.no_grad():
            self.t_cube = net.phi_cube(cube_codes).double().numpy()  # (codes, H)
            self.t_cand = net.phi_cand(cand_codes).double().numpy()
        self.cube = _np_mlp(net.cube)
        self.cell = _np_mlp(net.cell)
        self.done_w = float(net.done.weight.detach()[0, 0])
        self.done_b = float(net.done.bias.detach()[0])


class NumpyRelational(NumpyHeads):
    """The relational design in numpy for fast batch-1 decisions (a test holds it equal to
    :class:`RearrangeNet`). ``phi`` is precomputed as two 8-row tables."""

    def __init__(self, net: RearrangeNet) -> None:
        if net.cfg.design != "relational":
            raise NeuroplannerError("the numpy path implements the relational design only")
        super().__init__(net, CODES, CODES)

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
        """One episode's logits ``[Pick 0..N-1, Done, Place cand 0..M-1]`` (N, M from input),
        positions as coordinates, by comparing every pair: O(N^2), any domain (the grid has
        the faster :meth:`grid_logits`)."""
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

    dense = logits  # the O(N^2) path by name, which :meth:`grid_logits` is held to

    def grid_logits(
        self, pos: np.ndarray, held: np.ndarray, goal: np.ndarray, buffer: np.ndarray, grid: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Logits for ``E`` grid episodes of ``N`` cubes at once, from integer cells
        ``x * grid + y``: ``pos`` (E, N) with -1 while held, ``held`` (E,) with -1 for an empty
        hand, ``goal`` (E, N), ``buffer`` (E,). Returns the logits (E, N + 1 + M) and the
        candidate cells (E, M), -1 where off the table.

        Each relation holds for at most one cube ``j`` (a cell holds one cube, goals are
        distinct), so per token only three ``j`` can have a nonzero code — the cube on its
        goal, the cube whose goal it stands on, the held cube — and they are found by one
        sorted lookup of (episode, cell) ids: O(E N log(E N)), where :meth:`dense` is O(N^2).
        """
        e, n = pos.shape
        cand = candidate_cells(goal, buffer, grid)  # (E, M)
        rows = np.arange(e)[:, None] * grid * grid
        pid = np.where(pos >= 0, pos + rows, -1)
        gid = goal + rows
        cid = np.where(cand >= 0, cand + rows, -1)
        bid = buffer[:, None] + rows
        occ_goal = _lookup(pid, gid)  # flat index (episode * N + j) of the cube on i's goal
        occ_goal = np.where(occ_goal >= 0, occ_goal % n, -1)
        owner_pos = _lookup(gid, pid)
        owner_pos = np.where(owner_pos >= 0, owner_pos % n, -1)
        hs = np.broadcast_to(held[:, None], (e, n))
        idx = np.broadcast_to(np.arange(n)[None], (e, n))
        m_cube = _sparse_pool((occ_goal, owner_pos, hs), occ_goal, owner_pos, hs, idx, self.t_cube)
        empty = (held < 0).astype(np.float64)
        own = np.stack(
            [
                idx == held[:, None],
                pos == goal,
                pos == buffer[:, None],
                np.repeat(empty[:, None], n, 1),
            ],
            -1,
        )
        pick = self.cube(np.concatenate([own, m_cube], -1))[..., 0]  # (E, N)
        occ_c = _lookup(pid, cid)
        occ_c = np.where(occ_c >= 0, occ_c % n, -1)
        owner_c = _lookup(gid, cid)
        owner_c = np.where(owner_c >= 0, owner_c % n, -1)
        m = cand.shape[1]
        hc = np.broadcast_to(held[:, None], (e, m))
        m_cell = _sparse_pool((occ_c, owner_c, hc), occ_c, owner_c, hc, None, self.t_cand)
        own_c = np.stack([cid == bid, np.repeat(empty[:, None], m, 1)], -1)
        cell = self.cell(np.concatenate([own_c, m_cell], -1))[..., 0]  # (E, M)
        cell = np.where(cand >= 0, cell, NEG)
        done = (self.done_w * empty + self.done_b)[:, None]
        return np.concatenate([pick, done, cell], -1), cand

    def token_logit(self, own: tuple[float, ...], codes: frozenset[int]) -> float:
        """A cube token's Pick logit from its own bits and the relation codes present."""
        m = np.zeros(self.t_cube.shape[1])
        for c in codes:
            m = np.maximum(m, self.t_cube[c])
        return float(self.cube(np.concatenate([own, m])[None])[0, 0])

    def cell_logit(self, own: tuple[float, ...], codes: frozenset[int]) -> float:
        """A candidate cell's Place logit from its own bits and the relation codes present."""
        m = np.zeros(self.t_cand.shape[1])
        for c in codes:
            m = np.maximum(m, self.t_cand[c])
        return float(self.cell(np.concatenate([own, m])[None])[0, 0])


def _lookup(keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    """For each query id the flat index of the (unique) equal key, else -1 (-1 never matches)."""
    keys, shape = keys.ravel(), query.shape
    query = query.ravel()
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    at = np.minimum(np.searchsorted(sk, query), len(sk) - 1)
    hit = (sk[at] == query) & (query >= 0)
    return np.where(hit, order[at], -1).reshape(shape)


def _sparse_pool(
    js: tuple[np.ndarray, ...],
    bit0: np.ndarray,
    bit1: np.ndarray,
    bit2: np.ndarray,
    self_idx: np.ndarray | None,
    table: np.ndarray,
) -> np.ndarray:
    """Max of ``table[code(j)]`` over the few ``j`` that can relate to each row."""
    out = np.zeros((*bit0.shape, table.shape[1]))
    for j in js:
        ok = j >= 0
        if self_idx is not None:
            ok &= j != self_idx
        code = (j == bit0) * 1 + (j == bit1) * 2 + (j == bit2) * 4
        np.maximum(out, np.where(ok[..., None], table[np.where(ok, code, 0)], 0.0), out=out)
    return out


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
