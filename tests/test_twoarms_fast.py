"""The learned two-arm policy's fast path against the one it replaced: the option bits'
array version against the plain loops, the lean forward against the module's, and episodes
against the makespans recorded before the change."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
from twoarms_reference import reference_options

from neuroplanner.networks.twoarms import scores
from neuroplanner.online.twoarms import load_twoarms_planner
from neuroplanner.world.harness import run_episode
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.twoarms import TwoArmDomain, TwoArmsEnv, random_state
from neuroplanner.world.twoarms.features import options


@pytest.mark.parametrize(("grid", "split", "n"), [(4, 0.6, 3), (10, 0.5, 8), (16, 0.7, 60)])
def test_option_bits_equal_the_plain_loops(grid: int, split: float, n: int) -> None:
    rng = np.random.default_rng(grid)
    dom = TwoArmDomain(grid, split)
    for _ in range(6):
        task = random_task(dom.table, n, rng)
        state = random_state(dom, n, rng)
        for arm in (0, 1):
            others = [None, *reference_options(dom, task, state, 1 - arm, None).actions[:25]]
            for other in others:
                ref = reference_options(dom, task, state, arm, other)
                new = options(dom, task, state, arm, other)
                assert new.actions == ref.actions
                assert new.features.dtype == ref.features.dtype
                assert np.array_equal(new.features, ref.features)


def test_the_lean_forward_gives_the_modules_bits() -> None:
    env = TwoArmsEnv(cubes=20, grid=10, split=0.6)
    net = load_twoarms_planner("two-arms", env.domain).net
    rng = np.random.default_rng(1)
    with torch.no_grad():
        for _ in range(40):
            task = random_task(env.domain.table, 20, rng)
            state = random_state(env.domain, 20, rng)
            x = torch.from_numpy(options(env.domain, task, state, 0, None).features)[None]
            full, _ = net(x, torch.ones(x.shape[:2], dtype=torch.bool))
            assert torch.equal(scores(net, x), full)


# the episodes as the commit before the change ran them (43a03e7: plain-loop options and the
# module's forward), seeds 50,000 on: the first 20 makespans of docs/results/two-arms-1000.json's
# 2x10 p 0.45 q 0.05 split 0.6 cell, and N 16 G 10 split 0.7 p 0.2 q 0.05's first six with
# a digest of every joint action they sent
RECORDED = [
    (
        (2, 10, 0.6, 0.45, 0.05),
        [11, 8, 4, 9, 2, 5, 14, 24, 4, 8, 8, 14, 11, 5, 7, 8, 8, 13, 13, 14],
        None,
    ),
    ((16, 10, 0.7, 0.2, 0.05), [34, 28, 29, 38, 32, 26], "7ad1e628f1df72b4"),
]


@pytest.mark.parametrize(("cell", "steps", "digest"), RECORDED)
def test_the_scalar_loop_keeps_the_recorded_episodes(
    cell: tuple[int, int, float, float, float], steps: list[int], digest: str | None
) -> None:
    n, g, split, p, q = cell
    env = TwoArmsEnv(cubes=n, grid=g, split=split, p=p, q=q)
    pol = load_twoarms_planner("two-arms", env.domain)
    recs = [run_episode(env, pol, seed=50_000 + i, keep=True) for i in range(len(steps))]
    assert [r.steps for r in recs] == steps and all(r.success for r in recs)
    if digest is not None:
        actions = repr([r.actions for r in recs]).encode()
        assert hashlib.sha256(actions).hexdigest()[:16] == digest
