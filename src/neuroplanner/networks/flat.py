"""The fixed-input baseline in the thesis's style: a memory MLP over a flat encoding of exactly
``n_cubes`` cubes (thesis §4.1.4: the first observation, here the task spec, is fed back at
every step). It cannot take another N; it is kept for the comparison table at N = 4.

Input (from :func:`neuroplanner.data.rearrange.flat_rows`): per cube a one-hot x and y of its
cell with an extra "held" slot, the hand bit, and the memory: every goal's and the buffer's
one-hot x and y. Outputs: ``[Pick 0..n-1, Done, Place]`` and the Place cell as arg_x, arg_y.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

NEG = -1e9


@dataclass(frozen=True)
class FlatConfig:
    """The architecture; saved beside the weights."""

    n_cubes: int = 4
    """the one cube count it takes"""
    grid: int = 10
    """the one grid size it takes (one-hot coordinates)"""
    units: int = 128
    layers: int = 3

    @property
    def n_input(self) -> int:
        g, n = self.grid, self.n_cubes
        return n * 2 * (g + 1) + 1 + n * 2 * g + 2 * g

    def to_dict(self) -> dict:
        return {"design": "flat", **asdict(self)}


class FlatNet(nn.Module):
    """``forward(batch) -> ((cls, arg_x, arg_y), loss)``."""

    def __init__(self, cfg: FlatConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dims = [cfg.n_input] + [cfg.units] * cfg.layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            mods += [nn.Linear(a, b), nn.ReLU()]
        self.core = nn.Sequential(*mods)
        self.cls = nn.Linear(cfg.units, cfg.n_cubes + 2)
        self.arg_x = nn.Linear(cfg.units, cfg.grid)
        self.arg_y = nn.Linear(cfg.units, cfg.grid)

    def forward(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[tuple[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor | None]:
        z = self.core(batch["flat"])
        cls, ax, ay = self.cls(z), self.arg_x(z), self.arg_y(z)
        loss = None
        if "cls_label" in batch:
            right = cls.masked_fill(~batch["cls_label"], NEG).logsumexp(-1)
            loss = (cls.logsumexp(-1) - right).mean()
            place = batch["is_place"]
            if place.any():
                cell = batch["cell"][place]
                loss = loss + F.cross_entropy(ax[place], cell[:, 0]) * place.float().mean()
                loss = loss + F.cross_entropy(ay[place], cell[:, 1]) * place.float().mean()
        return (cls, ax, ay), loss
