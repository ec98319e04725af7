"""Imitation into the RL net: behaviour cloning and DAgger on the size-independent cell spaces.

The imitation side of issue 21's research question, on the same network the RL recipe trains
(:class:`~neuroplanner.networks.cells.RelCellNet` over ``world.cell_wrappers.rl_cells``) and
the same tables (Rearrange-v0 at N 2, 2, 3, 3, 4, 4, 4, 4 on G 10, p 0.2, q 0), so the curves
sit on the RL curve's axes with expert-labelled steps for environment steps.

A run is ``rounds + 1`` rounds of ``steps // (rounds + 1)`` labelled steps each (round 0 gets
the remainder). Round 0 plays the optimal expert (``world.rearrange.expert_action``); every
later round plays the expert again (behaviour cloning, ``dagger=False``) or the net's own
greedy masked policy with the expert's choice recorded as the label (DAgger, Ross, Gordon and
Bagnell 2011, with beta = 0 after round 0). After each round the net is trained ``epochs``
epochs of cross-entropy on everything labelled so far (the aggregate), one Adam throughout.
Failures (``p``) happen in every round, so the expert's recovery is labelled too.

Episode ``k`` of a run (counted over its rounds) is on ``cubes[k % len(cubes)]`` cubes,
seeded ``100,000 * seed + k``: below the test seeds (1,000,000 on) while ``seed < 10``.
Same config, same bytes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.cells import RelCellNet
from neuroplanner.world.cell_wrappers import rl_cells
from neuroplanner.world.rearrange import expert_action
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE

SEED_STRIDE = 100_000  # episode seeds of training seed s: s * SEED_STRIDE + k


@dataclass(frozen=True)
class CloneConfig:
    """One imitation run into a :class:`RelCellNet`."""

    cubes: tuple[int, ...] = (2, 2, 3, 3, 4, 4, 4, 4)
    """the cube count of episode k is ``cubes[k % len(cubes)]`` (the RL recipe's mix)"""
    grid: int = 10
    """the training grid"""
    p: float = 0.2
    """failure probability while collecting"""
    steps: int = 5000
    """expert-labelled steps in all, over every round"""
    rounds: int = 0
    """rounds after round 0 (the expert's rollouts); each adds ``steps // (rounds + 1)``"""
    dagger: bool = False
    """later rounds play the net's own greedy masked policy (DAgger), else the expert (BC)"""
    epochs: int = 20
    """epochs of cross-entropy on the aggregate after each round"""
    lr: float = 1e-3
    """Adam's learning rate"""
    batch: int = 256
    """minibatch"""
    seed: int = 0
    """seeds the episodes and the shuffling"""

    def __post_init__(self) -> None:
        if self.steps < self.rounds + 1 or self.rounds < 0 or self.epochs < 1:
            raise NeuroplannerError(
                f"imitation needs steps >= rounds + 1 and epochs >= 1, got steps {self.steps}, "
                f"rounds {self.rounds}, epochs {self.epochs}"
            )
        if not self.cubes or min(self.cubes) < 1:
            raise NeuroplannerError(f"cubes must name cube counts >= 1, got {self.cubes}")


@dataclass
class Batch:
    """Labelled steps: the observation, the expert's label, the action actually played."""

    obs: np.ndarray  # (S, C * G2) float32
    label: np.ndarray  # (S,) int64, the expert's cell action
    acted: np.ndarray  # (S,) int64, what was played (the label in expert rounds)


def greedy(net: RelCellNet, obs: np.ndarray, mask: np.ndarray) -> int:
    """The net's greedy masked cell action."""
    with torch.no_grad():
        logits = net.forward_actor(torch.as_tensor(obs[None]))[0]
    return int(logits.masked_fill(~torch.as_tensor(mask), -torch.inf).argmax())


class Collector:
    """Episodes on ``cfg.cubes`` in turn, continued over rounds; one env per cube count."""

    def __init__(self, cfg: CloneConfig) -> None:
        self.cfg, self.episode = cfg, 0
        self.envs = {
            n: rl_cells(gym.make(REARRANGE, cubes=n, grid=cfg.grid, p=cfg.p))
            for n in set(cfg.cubes)
        }

    def collect(self, steps: int, net: RelCellNet | None) -> Batch:
        """``steps`` labelled steps; the net plays when given, else the expert. A round ends
        mid-episode; the next round starts a new one."""
        obs_l: list[np.ndarray] = []
        label_l: list[int] = []
        acted_l: list[int] = []
        done = True
        env: gym.Env = self.envs[self.cfg.cubes[0]]
        while len(obs_l) < steps:
            if done:
                n = self.cfg.cubes[self.episode % len(self.cfg.cubes)]
                env = self.envs[n]
                obs, info = env.reset(seed=self.cfg.seed * SEED_STRIDE + self.episode)
                self.episode += 1
            inner: Any = env.unwrapped
            label = env.get_wrapper_attr("index")(
                expert_action(inner.domain, inner.task, inner.state)
            )
            act = label if net is None else greedy(net, obs, info["action_mask"])
            obs_l.append(obs)
            label_l.append(label)
            acted_l.append(act)
            obs, _, term, trunc, info = env.step(act)
            done = term or trunc
        return Batch(
            np.stack(obs_l).astype(np.float32),
            np.asarray(label_l, dtype=np.int64),
            np.asarray(acted_l, dtype=np.int64),
        )


def clone(
    net: RelCellNet,
    cfg: CloneConfig,
    after_round: Callable[[int, int], None] | None = None,
) -> list[Batch]:
    """Train ``net`` in place by behaviour cloning or DAgger (``cfg.dagger``); returns the
    batches of each round. ``after_round(round, labelled_so_far)`` runs after each round's
    training (the bench measures success there)."""
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    collector = Collector(cfg)
    chunk = cfg.steps // (cfg.rounds + 1)
    batches: list[Batch] = []
    for r in range(cfg.rounds + 1):
        steps = chunk + (cfg.steps - chunk * (cfg.rounds + 1) if r == 0 else 0)
        learner = net.eval() if cfg.dagger and r > 0 else None
        batches.append(collector.collect(steps, learner))
        net.train()
        x = torch.as_tensor(np.concatenate([b.obs for b in batches]))
        y = torch.as_tensor(np.concatenate([b.label for b in batches]))
        for _ in range(cfg.epochs):
            for idx in torch.randperm(len(x), generator=gen).split(cfg.batch):
                loss = torch.nn.functional.cross_entropy(net.forward_actor(x[idx]), y[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
        net.eval()
        if after_round is not None:
            after_round(r, len(x))
    return batches
