"""The networks, in one file (thesis §4.1.4, Fig. 4.3, 4.6, 4.10, 4.12).

``forward(x, targets, masks) -> (outputs, loss)`` runs a whole sequence; ``step(x_t, state)``
runs one observation with the recurrent state carried, and gives the same outputs (a test
proves it). Shapes: B batch, T time, F input features, U units.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from neuroplanner.encoding import Head
from neuroplanner.errors import NeuroplannerError

State = tuple[torch.Tensor, ...]


@dataclass(frozen=True)
class ModelConfig:
    """The architecture; saved with every checkpoint so that it describes itself."""

    n_input: int
    """width of the encoded observation"""
    heads: tuple[Head, ...]
    """output heads: the action softmax and the argument heads"""
    core: str = "lstm"
    """lstm | gru (thesis App. A) | mlp (feed-forward, needs memory=True to see the task)"""
    layers: int = 3
    """stacked recurrent layers (thesis: 1, 3, 5)"""
    units: int = 50
    """units per layer (thesis: 50)"""
    memory: bool = False
    """feed the first observation back at every step: an external memory of the task"""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        d = dict(d)
        d["heads"] = tuple(Head(**h) for h in d["heads"])
        return cls(**d)


@dataclass
class Outputs:
    """Per-head raw outputs: logits for class heads, values for regression heads."""

    heads: dict[str, torch.Tensor] = field(default_factory=dict)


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
        if cfg.core == "mlp":
            dims = [n_in] + [cfg.units] * cfg.layers
            mods: list[nn.Module] = []
            for a, b in zip(dims[:-1], dims[1:], strict=True):
                mods += [nn.Linear(a, b), nn.ReLU()]
            self.core: nn.Module = nn.Sequential(*mods)
        else:
            self.core = CORES[cfg.core](n_in, cfg.units, cfg.layers, batch_first=True)
        self.heads = nn.ModuleDict({h.name: nn.Linear(cfg.units, h.size) for h in cfg.heads})

    # --- state -------------------------------------------------------------------------------
    def initial_state(self, batch: int) -> State:
        """Zeros; the memory slot (last) is filled by the first observation."""
        cfg = self.cfg
        h = torch.zeros(cfg.layers, batch, cfg.units)
        x0 = torch.zeros(batch, cfg.n_input)
        seen = torch.zeros(batch, 1)
        if cfg.core == "lstm":
            return (h, h.clone(), x0, seen)
        if cfg.core == "gru":
            return (h, x0, seen)
        return (x0, seen)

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
        if self.cfg.core == "mlp":
            h = self.core(x)
        else:
            h, _ = self.core(x)  # (B, T, U)
        out = {name: head(h) for name, head in self.heads.items()}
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
        if cfg.core == "mlp":
            h = self.core(inp)
            new: State = (x0, seen)
        elif cfg.core == "lstm":
            y, (hh, cc) = self.core(inp[:, None], (state[0], state[1]))
            h, new = y[:, 0], (hh, cc, x0, seen)
        else:
            y, hh = self.core(inp[:, None], state[0])
            h, new = y[:, 0], (hh, x0, seen)
        return {name: head(h) for name, head in self.heads.items()}, new


CORES = {"lstm": nn.LSTM, "gru": nn.GRU, "mlp": None}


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
