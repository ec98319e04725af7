"""The DAgger recipe's lockstep closed loop runs through the harness's vector loop: held to
the plain loop it was (whose draws the shipped rearrangement models are made of)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from neuroplanner.data.rearrange import Spec, advance, spec_of
from neuroplanner.errors import NeuroplannerError
from neuroplanner.training.recipe import Episode, Rule, expert_policy, rollout
from neuroplanner.world.domain import DONE, Action, Domain, State, Task, pick, place
from neuroplanner.world.rearrange import Disturbance, random_task, solved, step_budget
from neuroplanner.world.rearrange_env import RearrangeEnv


def _plain_rollout(
    domain: Domain,
    policy: Rule,
    tasks: Sequence[Task],
    p: float,
    rngs: Sequence[np.random.Generator],
    q: float = 0.0,
    budget: int | None = None,
) -> list[Episode]:
    """The loop ``rollout`` was before the harness ran it."""
    disturb = Disturbance(q)
    eps = [Episode(t) for t in tasks]
    specs = [spec_of(domain, t) for t in tasks]
    states = [t.initial_state for t in tasks]
    limits = [budget if budget is not None else step_budget(t.n_cubes) for t in tasks]
    live = list(range(len(tasks)))
    while live:
        acts = policy([tasks[i] for i in live], [specs[i] for i in live], [states[i] for i in live])
        still: list[int] = []
        for i, a in zip(live, acts, strict=True):
            ep = eps[i]
            ep.states.append(states[i])
            if a == DONE:
                ep.success, ep.ended = solved(domain, tasks[i], states[i]), True
                continue
            nxt = advance(domain, states[i], a, p, rngs[i])
            ep.steps += 1
            if nxt is None or ep.steps >= limits[i]:
                ep.ended = nxt is None
                continue
            states[i] = disturb.apply(domain, nxt, rngs[i])
            still.append(i)
        live = still
    return eps


def _careless(domain: Domain, seed: int) -> Rule:
    """The expert, but a fifth of its decisions a random pick, place or Done (inapplicable
    ones and Done on an unsolved table among them)."""
    rng = np.random.default_rng(seed)
    expert = expert_policy(domain)

    def rule(tasks: Sequence[Task], specs: Sequence[Spec], states: Sequence[State]) -> list:
        out: list[Action] = []
        for a, t in zip(expert(tasks, specs, states), tasks, strict=True):
            u = rng.random()
            if u < 0.1:
                a = pick(int(rng.integers(t.n_cubes)))
            elif u < 0.18:
                a = place(*domain.random_pos(rng))
            elif u < 0.2:
                a = DONE
            out.append(a)
        return out

    return rule


@pytest.mark.parametrize("continuous", [False, True])
@pytest.mark.parametrize(("q", "budget"), [(0.0, None), (0.1, None), (0.1, 5)])
def test_rollout_is_the_plain_lockstep_loop(continuous: bool, q: float, budget: int | None) -> None:
    domain = Domain(6, continuous)
    rng = np.random.default_rng(3)
    tasks = [random_task(domain, int(rng.integers(1, 5)), rng) for _ in range(30)]
    for seed, p in ((0, 0.3), (1, 0.0)):
        got = rollout(
            domain,
            _careless(domain, seed),
            tasks,
            p,
            [np.random.default_rng(i) for i in range(30)],
            q=q,
            budget=budget,
            keep_states=True,
        )
        want = _plain_rollout(
            domain,
            _careless(domain, seed),
            tasks,
            p,
            [np.random.default_rng(i) for i in range(30)],
            q=q,
            budget=budget,
        )
        assert got == want
    outcomes = {(e.success, e.ended) for e in want}  # solved; Done unsolved or inapplicable
    assert {(True, True), (False, True)} <= outcomes
    assert budget is None or (False, False) in outcomes  # cut by the budget


def test_rollout_keeps_states_only_when_asked_and_takes_no_tasks() -> None:
    domain = Domain(10)
    rng = np.random.default_rng(0)
    tasks = [random_task(domain, 3, rng) for _ in range(4)]
    eps = rollout(
        domain, expert_policy(domain), tasks, 0.2, [np.random.default_rng(i) for i in range(4)]
    )
    assert all(e.success and e.ended and not e.states and e.steps >= 6 for e in eps)
    assert rollout(domain, expert_policy(domain), [], 0.2, []) == []


def test_rearrange_env_refuses_an_rng_that_is_no_generator() -> None:
    with pytest.raises(NeuroplannerError, match="rng must be a numpy.random.Generator"):
        RearrangeEnv().reset(options={"rng": 3})
