"""The networks, in one file (thesis §4.1.4, Fig. 4.3, 4.6, 4.10, 4.12).

``forward(x, targets, masks) -> (outputs, loss)`` runs a whole sequence; ``step(x_t, state)``
runs one observation with the recurrent state carried, and gives the same outputs (a test
proves it). Shapes: B batch, T time, F input features, U units.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.config import CORES, ModelConfig
from neuroplanner.world.encoding import Head

State = tuple[torch.Tensor, ...]


class PlannerNet(nn.Module):
    """A recurrent (or memory-fed feed-forward) core with one linear layer per output head."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        if cfg.core not in CORES:
            raise NeuroplannerError(f"unknown core {cfg.core!r}: use one of {list(CORES)}")
        if cfg.layers < 1 or cfg.units < 1:
            raise NeuroplannerError("layers and units must be at least 1")
        self.cfg = cfg
        n_in = cfg.n_input * (2 if cfg.memory else 1)
        if cfg.compare:
            if not cfg.pointer:
                raise NeuroplannerError("compare needs the cells of a pointer model")
            n_in += len(cfg.pointer) * (len(cfg.pointer) - 1) // 2
        if cfg.core == "mlp":
            dims = [n_in] + [cfg.units] * cfg.layers
            mods: list[nn.Module] = []
            for a, b in zip(dims[:-1], dims[1:], strict=True):
                mods += [nn.Linear(a, b), nn.ReLU()]
            self.core: nn.Module = nn.Sequential(*mods)
        else:
            rnn = nn.LSTM if cfg.core == "lstm" else nn.GRU
            self.core = rnn(n_in, cfg.units, cfg.layers, batch_first=True)
        self.heads = nn.ModuleDict(
            {
                h.name: nn.Linear(cfg.units, h.size)
                for h in cfg.heads
                if not (cfg.pointer and h.name in POINTED)
            }
        )
        if cfg.pointer:  # one choice among the cells, plus "no argument"
            self.ptr = nn.Linear(cfg.units, len(cfg.pointer) + 1)

    # --- state -------------------------------------------------------------------------------
    def initial_state(self, batch: int) -> State:
        """Zeros; the memory slot (last) is filled by the first observation."""
        return tuple(torch.zeros(shape) for shape in state_shapes(self.cfg, batch))

    # --- whole sequence ------------------------------------------------------------------------
    def forward(
        self,
        x: torch.Tensor,  # (B, T, F)
        targets: dict[str, torch.Tensor] | None = None,
        masks: dict[str, torch.Tensor] | None = None,
        weights: dict[str, float] | None = None,
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor | None]:
        if self.cfg.memory:
            x = torch.cat([x, x[:, :1].expand_as(x)], dim=-1)  # (B, T, 2F)
        core_in = torch.cat([x, self._compare(x)], -1) if self.cfg.compare else x
        if self.cfg.core == "mlp":
            h = self.core(core_in)
        else:
            h, _ = self.core(core_in)  # (B, T, U)
        out = self._heads(h, x)
        if targets is None:
            return out, None
        assert masks is not None
        return out, self.loss(out, targets, masks, weights or {})

    def loss(
        self,
        out: dict[str, torch.Tensor],
        targets: dict[str, torch.Tensor],
        masks: dict[str, torch.Tensor],
        weights: dict[str, float],
    ) -> torch.Tensor:
        """Weighted sum of per-head losses, padded (masked-out) steps excluded."""
        total = torch.zeros(())
        for head in self.cfg.heads:
            total = total + weights.get(head.name, 1.0) * head_loss(
                head, out[head.name], targets[head.name], masks[head.name]
            )
        return total

    # --- one step ----------------------------------------------------------------------------
    def step(self, x: torch.Tensor, state: State) -> tuple[dict[str, torch.Tensor], State]:
        """One observation (B, F) in, per-head outputs (B, size) and the new state out."""
        cfg = self.cfg
        x0, seen = state[-2], state[-1]
        x0 = torch.where(seen > 0, x0, x)  # the first observation is remembered
        seen = torch.ones_like(seen)
        inp = torch.cat([x, x0], -1) if cfg.memory else x
        core_in = torch.cat([inp, self._compare(inp)], -1) if cfg.compare else inp
        if cfg.core == "mlp":
            h = self.core(core_in)
            new: State = (x0, seen)
        elif cfg.core == "lstm":
            y, (hh, cc) = self.core(core_in[:, None], (state[0], state[1]))
            h, new = y[:, 0], (hh, cc, x0, seen)
        else:
            y, hh = self.core(core_in[:, None], state[0])
            h, new = y[:, 0], (hh, x0, seen)
        return self._heads(h, inp), new

    def _compare(self, inp: torch.Tensor) -> torch.Tensor:
        cells = self._cells(inp)  # (..., S, 2G)
        sims = cells @ cells.transpose(-1, -2)  # (..., S, S)
        i, j = torch.triu_indices(len(self.cfg.pointer), len(self.cfg.pointer), 1)
        return sims[..., i, j]

    def _cells(self, inp: torch.Tensor) -> torch.Tensor:
        g = self.cfg.cell_width
        return torch.stack(
            [
                torch.cat([inp[..., x : x + g], inp[..., y : y + g]], -1)
                for x, y in self.cfg.pointer
            ],
            -2,
        )

    def _heads(self, h: torch.Tensor, inp: torch.Tensor) -> dict[str, torch.Tensor]:
        out = {name: head(h) for name, head in self.heads.items()}
        if self.cfg.pointer:
            g = self.cfg.cell_width
            pi = torch.softmax(self.ptr(h), -1)  # (..., S + 1)
            for name, k in (("arg_x", 0), ("arg_y", 1)):
                cells = torch.stack([inp[..., o[k] : o[k] + g] for o in self.cfg.pointer], -2)
                p = torch.cat([(pi[..., :-1, None] * cells).sum(-2), pi[..., -1:]], -1)
                out[name] = torch.log(p + 1e-9)  # (..., G + 1) log-probabilities
        return out


POINTED = ("arg_x", "arg_y")


def state_shapes(cfg: ModelConfig, batch: int) -> list[tuple[int, ...]]:
    """The shapes of the carried state: the recurrent state (LSTM: h and c, GRU: h, MLP:
    none), then the remembered first observation and the "seen it" flag."""
    h = (cfg.layers, batch, cfg.units)
    rec = {"lstm": [h, h], "gru": [h]}.get(cfg.core, [])
    return [*rec, (batch, cfg.n_input), (batch, 1)]


def head_loss(
    head: Head, out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Cross-entropy (class) or MSE (regress) averaged over the unmasked steps."""
    m = mask.reshape(-1)
    if not m.any():
        return torch.zeros(())
    if head.kind == "class":
        logits = out.reshape(-1, head.size)[m]
        return F.cross_entropy(logits, target.reshape(-1)[m])
    pred = out.reshape(-1, head.size)[m]
    return F.mse_loss(pred, target.reshape(-1, head.size)[m])


def predict(head: Head, out: torch.Tensor) -> torch.Tensor:
    """The head's decision: argmax class, or the regressed value."""
    return out.argmax(-1) if head.kind == "class" else out


def n_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


class NumpyStepper:
    """``PlannerNet.step`` re-done in numpy for inference: batch-1 decisions without torch's
    per-call overhead (a test holds it equal to the torch step)."""

    def __init__(self, model: PlannerNet) -> None:
        self.cfg = model.cfg
        sd = {k: v.detach().numpy().astype(np.float32) for k, v in model.state_dict().items()}
        self.sd = sd
        self.head_w = {
            h.name: (sd[f"heads.{h.name}.weight"].T.copy(), sd[f"heads.{h.name}.bias"])
            for h in self.cfg.heads
            if f"heads.{h.name}.weight" in sd
        }
        if self.cfg.pointer:
            self.ptr = (sd["ptr.weight"].T.copy(), sd["ptr.bias"])
            g = self._grid = self.cfg.cell_width
            self._cell_idx = np.array(  # (S, 2G): each seen cell's x then y one-hot
                [[*range(x, x + g), *range(y, y + g)] for x, y in self.cfg.pointer]
            )
            self._pairs = np.triu_indices(len(self.cfg.pointer), 1)
        if self.cfg.core == "mlp":
            n = len([k for k in sd if k.startswith("core.") and k.endswith(".weight")])
            self.mlp = [
                (sd[f"core.{2 * i}.weight"].T.copy(), sd[f"core.{2 * i}.bias"]) for i in range(n)
            ]
        else:
            self.rnn = [
                (
                    sd[f"core.weight_ih_l{i}"].T.copy(),
                    sd[f"core.weight_hh_l{i}"].T.copy(),
                    sd[f"core.bias_ih_l{i}"]
                    + (0 if self.cfg.core == "gru" else sd[f"core.bias_hh_l{i}"]),
                    sd[f"core.bias_hh_l{i}"],
                )
                for i in range(self.cfg.layers)
            ]

    def initial_state(self, batch: int) -> tuple[np.ndarray, ...]:
        return tuple(np.zeros(shape, np.float32) for shape in state_shapes(self.cfg, batch))

    def step(
        self, x: np.ndarray, state: tuple[np.ndarray, ...]
    ) -> tuple[dict[str, np.ndarray], tuple[np.ndarray, ...]]:
        x0, seen = state[-2], state[-1]
        if not seen.all():  # some row's first observation: remember it
            x0 = np.where(seen > 0, x0, x)
            seen = np.ones_like(seen)
        h = inp = np.concatenate([x, x0], -1) if self.cfg.memory else x
        cells = inp[:, self._cell_idx] if self.cfg.pointer else None  # (B, S, 2G)
        if self.cfg.compare:
            assert cells is not None  # compare needs pointer (checked by PlannerNet)
            sims = cells @ np.swapaxes(cells, -1, -2)
            h = np.concatenate([inp, sims[:, self._pairs[0], self._pairs[1]]], -1)
        if self.cfg.core == "mlp":
            for w, b in self.mlp:
                h = h @ w
                h += b
                np.maximum(h, 0.0, out=h)
            new: tuple[np.ndarray, ...] = (x0, seen)
        elif self.cfg.core == "lstm":
            hs, cs = state[0].copy(), state[1].copy()
            for i, (wi, wh, b, _) in enumerate(self.rnn):
                z = h @ wi + hs[i] @ wh + b
                u = z.shape[-1] // 4
                gi, gf, gg, go = z[:, :u], z[:, u : 2 * u], z[:, 2 * u : 3 * u], z[:, 3 * u :]
                cs[i] = _sigmoid(gf) * cs[i] + _sigmoid(gi) * np.tanh(gg)
                hs[i] = h = _sigmoid(go) * np.tanh(cs[i])
            new = (hs, cs, x0, seen)
        else:
            hs = state[0].copy()
            for i, (wi, wh, bi, bh) in enumerate(self.rnn):
                zi, zh = h @ wi + bi, hs[i] @ wh + bh
                u = zi.shape[-1] // 3
                ir, iz, in_ = zi[:, :u], zi[:, u : 2 * u], zi[:, 2 * u :]
                hr, hz, hn = zh[:, :u], zh[:, u : 2 * u], zh[:, 2 * u :]
                r, z = _sigmoid(ir + hr), _sigmoid(iz + hz)
                n = np.tanh(in_ + r * hn)
                hs[i] = h = (1 - z) * n + z * hs[i]
            new = (hs, x0, seen)
        out = {k: h @ w + b for k, (w, b) in self.head_w.items()}
        if self.cfg.pointer:
            z = h @ self.ptr[0]
            z += self.ptr[1]
            z -= z.max(-1, keepdims=True)
            pi = np.exp(z, out=z)
            pi /= pi.sum(-1, keepdims=True)
            g = self._grid
            assert cells is not None
            pxy = np.einsum("bs,bsk->bk", pi[:, :-1], cells)  # (B, 2G)
            pxy += 1e-9
            np.log(pxy, out=pxy)
            none = np.log(pi[:, -1:] + 1e-9)
            out["arg_x"] = np.concatenate([pxy[:, :g], none], -1)
            out["arg_y"] = np.concatenate([pxy[:, g:], none], -1)
        return out, new


def _sigmoid(v: np.ndarray) -> np.ndarray:
    return 0.5 * (np.tanh(0.5 * v) + 1.0)  # overflow-free logistic
