"""CellNet, the object-centric actor-critic over the RL wrappers' observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import neuroplanner
from neuroplanner.networks.cells import CellNet, cell_policy
from neuroplanner.world.wrappers import rl_ready


def test_cellnet_logits_follow_the_cells() -> None:
    torch.manual_seed(0)
    n, g = 2, 4
    net = CellNet(n, g, width=8)
    env = rl_ready(gym.make(neuroplanner.ENV_ID, grid=g, p=0.0))
    obs, _ = env.reset(seed=0)
    x = torch.as_tensor(obs)[None]
    logits, value = net(x)
    assert logits.shape == (1, n + g * g + 1) and value.shape == (1, 8)
    # move every plane by one permutation of the cells: the place logits move with them, the
    # pick, done and value outputs do not change (one network shared by every cell)
    perm = torch.as_tensor(np.random.default_rng(0).permutation(g * g))
    g2 = g * g
    held = slice(n * g2, n * g2 + n + 1)
    pos = x[:, : n * g2].reshape(1, n, g2)[..., perm].reshape(1, -1)
    rest = x[:, n * g2 + n + 1 :].reshape(1, n + 3, g2)[..., perm].reshape(1, -1)
    moved = torch.cat([pos, x[:, held], rest], 1)
    logits2, value2 = net(moved)
    torch.testing.assert_close(logits2[0, n : n + g2], logits[0, n : n + g2][perm])
    torch.testing.assert_close(logits2[0, :n], logits[0, :n])
    torch.testing.assert_close(logits2[0, -1], logits[0, -1])
    torch.testing.assert_close(value2, value)


def test_cell_policy_trains_under_maskable_ppo() -> None:
    contrib = pytest.importorskip("sb3_contrib")
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy

    env = rl_ready(gym.make(neuroplanner.ENV_ID, grid=5, p=0.2, max_steps=20), shaping="cost")
    policy = cell_policy(MaskableActorCriticPolicy, 2, 5)
    model = contrib.MaskablePPO(policy, env, n_steps=32, batch_size=32, n_epochs=1, seed=0)
    model.learn(64)
    obs, info = env.reset(seed=0)
    a, _ = model.predict(obs, action_masks=info["action_mask"], deterministic=True)
    assert info["action_mask"][int(a)]
    assert isinstance(model.policy.action_net, torch.nn.Identity)
