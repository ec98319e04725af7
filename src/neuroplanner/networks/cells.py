"""An object-centric actor-critic network for RL on the grid worlds' ``TaskObservation``.

The input is :func:`neuroplanner.world.wrappers.planes` (per cube its cell plane, the held cube
one-hot, per cube its goal plane, the buffer, occupied cells, the held cube's goal); the output
is one logit per :class:`~neuroplanner.world.wrappers.FlatActions` action and a value latent.
One small network is shared by every cell, so what it learns at one cell (place the held cube
where its goal is) holds at all 100: a flat MLP has 100 unrelated place outputs and must find
each cell's reward on its own. :func:`cell_policy` makes it a Stable-Baselines3 policy.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn


class CellNet(nn.Module):
    """Per-cell embeddings ``h`` (B, G2, W) from the cell's planes and the held one-hot; a Pick
    logit per cube from the embeddings of its cell, its goal cell and the mean; a Place logit
    per cell from its own embedding; ``Done`` and the value from the pooled cells."""

    def __init__(self, n: int, g: int, width: int = 64) -> None:
        super().__init__()
        self.n, self.g2 = n, g * g
        self.latent_dim_pi, self.latent_dim_vf = n + g * g + 1, width  # what SB3 reads
        c = 2 * n + 3 + n + 1  # per cell: the 2N + 3 planes, and the held one-hot everywhere
        self.cell = nn.Sequential(
            nn.Linear(c, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU()
        )
        self.place = nn.Linear(width, 1)
        self.pick = nn.Sequential(nn.Linear(3 * width, width), nn.ReLU(), nn.Linear(width, 1))
        self.done = nn.Linear(2 * width, 1)
        self.value = nn.Sequential(nn.Linear(2 * width, width), nn.ReLU())

    def _cells(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        n, g2 = self.n, self.g2
        b = x.shape[0]
        pos = x[:, : n * g2].reshape(b, n, g2)
        held = x[:, n * g2 : n * g2 + n + 1]
        rest = x[:, n * g2 + n + 1 :].reshape(b, n + 3, g2)  # goals, buffer, occupied, held goal
        planes = torch.cat([pos, rest], 1).transpose(1, 2)  # (B, G2, 2N + 3)
        feat = torch.cat([planes, held[:, None].expand(b, g2, n + 1)], -1)
        h = self.cell(feat)  # (B, G2, W)
        pooled = torch.cat([h.mean(1), h.max(1).values], -1)  # (B, 2W)
        return h, pooled, pos, rest[:, :n]

    def forward_actor(self, x: torch.Tensor) -> torch.Tensor:
        """(B, N + G2 + 1) logits in ``FlatActions`` order: Pick, Place, Done."""
        h, pooled, pos, goal = self._cells(x)
        at = pos @ h  # (B, N, W): the embedding of each cube's cell (zeros while held)
        to = goal @ h  # (B, N, W): of its goal cell
        mean = h.mean(1, keepdim=True).expand_as(at)
        pick = self.pick(torch.cat([at, to, mean], -1))[..., 0]  # (B, N)
        return torch.cat([pick, self.place(h)[..., 0], self.done(pooled)], -1)

    def forward_critic(self, x: torch.Tensor) -> torch.Tensor:
        """(B, W): the value latent SB3's value head reads."""
        return self.value(self._cells(x)[1])

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(x), self.forward_critic(x)


def cell_policy(base: type, n: int, g: int) -> type:
    """``base`` (SB3's ``ActorCriticPolicy`` or sb3-contrib's ``MaskableActorCriticPolicy``)
    with :class:`CellNet` as its latent network, for ``n`` cubes on a ``g`` x ``g`` grid; its
    action net passes the logits through as they are. The layers that give the logits start
    near zero (orthogonal, gain 0.01: what SB3 gives its own action net), so the first policy
    is uniform over the applicable actions; with SB3's gain of sqrt 2 for the latent network
    the goal cell's logit starts several units above or below the other cells' by the draw of
    the seed, and exploration finds it or never does."""

    class CellPolicy(base):
        def _build_mlp_extractor(self) -> None:
            self.mlp_extractor = CellNet(n, g)

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Identity()  # no parameters: the logits are CellNet's
            net: CellNet = self.mlp_extractor
            last = net.pick[-1]
            assert isinstance(last, nn.Linear)
            for layer in (net.place, last, net.done):
                nn.init.orthogonal_(layer.weight, gain=0.01)
                nn.init.zeros_(layer.bias)
            # the optimizer was built over these very parameters: re-initialized in place

    return CellPolicy


class RelCellNet(nn.Module):
    """The size-independent cell network over ``world.cell_wrappers.CellObservation``: one
    network per cell (its :data:`~neuroplanner.world.cell_wrappers.CHANNELS`), a context
    max-pooled over the cells and given back to each, then a Pick and a Place logit per cell
    and ``Done`` from the pooled cells. No weight depends on the cube count or the grid: the
    net trained at N 4 on a 10 x 10 grid runs as is at N 64 on 16 x 16 (``g`` only sets the
    logit count SB3 reads). The actor pools by max only (a mean would shift with the density of
    the table); the critic also gets the mean."""

    def __init__(self, g: int, channels: int, width: int = 64) -> None:
        super().__init__()
        self.channels = channels
        self.latent_dim_pi, self.latent_dim_vf = 2 * g * g + 1, width  # what SB3 reads
        self.cell = nn.Sequential(
            nn.Linear(channels, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU()
        )
        self.context = nn.Sequential(nn.Linear(width, width), nn.ReLU())
        self.mix = nn.Sequential(nn.Linear(2 * width, width), nn.ReLU())
        self.pick, self.place = nn.Linear(width, 1), nn.Linear(width, 1)
        self.done = nn.Linear(width, 1)
        self.value = nn.Sequential(nn.Linear(2 * width, width), nn.ReLU())

    def _cells(self, x: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        f = x.reshape(b, self.channels, -1).transpose(1, 2)  # (B, G2, C)
        h = self.cell(f)
        ctx = self.context(h.max(1).values)  # (B, W)
        return self.mix(torch.cat([h, ctx[:, None].expand_as(h)], -1))  # (B, G2, W)

    def _actor(self, z: torch.Tensor) -> torch.Tensor:
        done = self.done(z.max(1).values)
        return torch.cat([self.pick(z)[..., 0], self.place(z)[..., 0], done], -1)

    def _critic(self, z: torch.Tensor) -> torch.Tensor:
        return self.value(torch.cat([z.max(1).values, z.mean(1)], -1))

    def forward_actor(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 2 G2 + 1) logits in ``CellActions`` order: Pick per cell, Place per cell, Done."""
        return self._actor(self._cells(x))

    def forward_critic(self, x: torch.Tensor) -> torch.Tensor:
        """(B, W): the value latent SB3's value head reads."""
        return self._critic(self._cells(x))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self._cells(x)  # once for both heads: SB3 calls this in training
        return self._actor(z), self._critic(z)


def relcell_policy(base: type, g: int, channels: int) -> type:
    """``base`` (SB3's or sb3-contrib's actor-critic policy) with :class:`RelCellNet` as its
    latent network for a ``g`` x ``g`` grid; logits passed through, logit layers started near
    zero as in :func:`cell_policy`."""

    class RelCellPolicy(base):
        def _build_mlp_extractor(self) -> None:
            self.mlp_extractor = RelCellNet(g, channels)

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Identity()
            net: RelCellNet = self.mlp_extractor
            for layer in (net.pick, net.place, net.done):
                nn.init.orthogonal_(layer.weight, gain=0.01)
                nn.init.zeros_(layer.bias)

    return RelCellPolicy
