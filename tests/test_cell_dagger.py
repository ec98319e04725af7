"""Behaviour cloning and DAgger into RelCellNet (training/cell_dagger.py), on a tiny budget."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.cells import RelCellNet
from neuroplanner.training.cell_dagger import CloneConfig, clone
from neuroplanner.world.cell_wrappers import CHANNELS

TINY = CloneConfig(cubes=(2, 3), grid=4, steps=90, rounds=2, epochs=2, batch=32, seed=3)


def _net() -> RelCellNet:
    torch.manual_seed(0)
    return RelCellNet(g=4, channels=len(CHANNELS), width=16)


def test_dagger_plays_the_net_and_labels_with_the_expert() -> None:
    net = _net()
    seen: list[tuple[int, int]] = []
    batches = clone(net, replace(TINY, dagger=True), lambda r, n: seen.append((r, n)))
    assert [len(b.obs) for b in batches] == [30, 30, 30]
    assert seen == [(0, 30), (1, 60), (2, 90)]  # the aggregate grows round by round
    np.testing.assert_array_equal(batches[0].acted, batches[0].label)  # round 0: the expert
    # later rounds: the net's own greedy masked choice was played, the expert's kept as label
    assert any((b.acted != b.label).any() for b in batches[1:])


def test_cloning_plays_the_expert_in_every_round_and_is_deterministic() -> None:
    a, b = _net(), _net()
    ba, bb = clone(a, TINY), clone(b, TINY)
    for x, y in zip(ba, bb, strict=True):
        np.testing.assert_array_equal(x.acted, x.label)
        np.testing.assert_array_equal(x.obs, y.obs)
    for ta, tb in zip(a.state_dict().values(), b.state_dict().values(), strict=True):
        assert torch.equal(ta, tb)  # same config, same bytes


def test_cloning_learns_the_expert_on_its_own_states() -> None:
    net = _net()
    cfg = CloneConfig(cubes=(2,), grid=4, p=0.0, steps=400, epochs=30, batch=32, seed=1)
    (batch,) = clone(net, cfg)
    x = torch.as_tensor(batch.obs)
    with torch.no_grad():
        agree = (net.forward_actor(x).argmax(-1).numpy() == batch.label).mean()
    assert agree > 0.9


def test_bad_budgets_are_user_errors() -> None:
    with pytest.raises(NeuroplannerError, match="steps >= rounds"):
        CloneConfig(steps=2, rounds=3)
    with pytest.raises(NeuroplannerError, match="cube counts"):
        CloneConfig(cubes=())
