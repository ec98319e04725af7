"""Train the continuous-domain relational planner (``--design continuous``).

The grid recipe of :mod:`neuroplanner.training.rearrange` in [0,1]^2 (N <= 4, G = 10, p <= 0.2,
no disturbances): random legal states (cubes on, near and across goals, chains and cycles,
packed goals), every state of continuous-expert episodes with failures, then DAgger rounds of
the learner's own greedy episodes with failures, each state labelled with the set of optimal
outputs (:func:`~neuroplanner.data.rearrange_continuous.clabel_mask`). Same seed, same weights.

``neuroplanner train --task rearrange --design continuous --seed 0 --out DIR``
rebuilds the shipped model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from neuroplanner.data.rearrange import Spec
from neuroplanner.data.rearrange_continuous import (
    CExample,
    ccollate,
    cexample,
    cspec_of,
    random_cstate,
    train_task,
)
from neuroplanner.networks.relational_continuous import ContinuousNet
from neuroplanner.training.recipe import (
    Net,
    RearrangeConfig,
    Rule,
    dagger,
    expert_policy,
    visited,
)
from neuroplanner.training.recipe import decide_continuous as decide
from neuroplanner.world.domain import Action, Domain, State, Task


def domain_of(cfg: RearrangeConfig) -> Domain:
    return Domain(cfg.grid, continuous=True)


def policy_of(net: ContinuousNet, domain: Domain) -> Rule:
    """The network's greedy decisions (its own continuous spec of each task)."""

    def run(tasks: Sequence[Task], specs: Sequence[Spec], states: Sequence[State]) -> list[Action]:
        return decide(net, [cspec_of(domain, t) for t in tasks], states)

    return run


def _tasks(cfg: RearrangeConfig, domain: Domain, rng: np.random.Generator, k: int) -> list[Task]:
    return [train_task(domain, int(rng.choice(cfg.cubes)), rng) for _ in range(k)]


def _visited(
    cfg: RearrangeConfig, domain: Domain, policy: Rule, tasks: list[Task], rng: np.random.Generator
) -> list[CExample]:
    return [cexample(domain, t, s, rng) for t, s in visited(cfg, domain, policy, tasks, rng)]


def initial_data(cfg: RearrangeConfig, domain: Domain, rng: np.random.Generator) -> list[CExample]:
    """Random legal continuous states plus every state of expert episodes with failures."""
    data = [
        cexample(domain, t, random_cstate(domain, t, rng), rng)
        for t in _tasks(cfg, domain, rng, cfg.random_states)
    ]
    tasks = _tasks(cfg, domain, rng, cfg.expert_episodes)
    return data + _visited(cfg, domain, expert_policy(domain), tasks, rng)


def tensors_of(data: Sequence[CExample]) -> dict:
    return {k: torch.from_numpy(v) for k, v in ccollate(data).items()}


def train(
    cfg: RearrangeConfig, log: Callable[[str], None] = print, data: Sequence[object] | None = None
) -> tuple[Net, dict]:
    """Train the continuous design from scratch; the net and a record of what was done."""
    if data is not None:
        from neuroplanner.errors import NeuroplannerError

        raise NeuroplannerError("--data holds grid decisions; the continuous design draws its own")
    domain = domain_of(cfg)

    def initial(rng: np.random.Generator) -> list[CExample]:
        return initial_data(cfg, domain, rng)

    def dagger_round(net: Net, rng: np.random.Generator) -> list[CExample]:
        assert isinstance(net, ContinuousNet)
        tasks = _tasks(cfg, domain, rng, cfg.dagger_episodes)
        return _visited(cfg, domain, policy_of(net, domain), tasks, rng)

    return dagger(cfg, log, initial, dagger_round, tensors_of, {"domain": "continuous"})
