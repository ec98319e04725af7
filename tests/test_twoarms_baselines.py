"""Two-arm baselines: they meet the policy contract, solve the task, and the CP-SAT replanner
is optimal without failures and replans only when the world surprises it."""

from __future__ import annotations

import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.harness import run_episode
from neuroplanner.world.twoarms import Op, TwoArmsEnv, initial_state

pytest.importorskip("ortools")
from neuroplanner.baselines.twoarms import (
    BASELINES,
    CpSatReplanner,
    nearest_arm,
    one_arm_at_a_time,
)
from neuroplanner.baselines.twoarms_cpsat import optimal_makespan


def test_every_baseline_meets_the_contract_and_solves_under_failures() -> None:
    env = TwoArmsEnv(cubes=3, grid=4, p=0.3, q=0.05)
    for make in BASELINES.values():
        pol = make(env.domain)
        assert isinstance(pol.name, str)
        for seed in range(3):
            ep = run_episode(env, pol, seed=seed, keep=True)
            assert ep.success and ep.extras["arm_conflicts"] == 0 and ep.extras["inapplicable"] == 0


def test_replanner_is_optimal_without_failures_and_solves_once() -> None:
    env = TwoArmsEnv(cubes=3, grid=4)
    for seed in range(4):
        env.reset(seed=seed)
        assert env.task is not None
        best = optimal_makespan(env.domain, env.task, initial_state(env.task)).makespan
        pol = CpSatReplanner(env.domain)
        ep = run_episode(env, pol, seed=seed, task=env.task, keep=True)
        assert ep.success and ep.steps == best
        assert pol.solves == (1 if best else 0)


def test_replanner_replans_after_a_failure() -> None:
    env = TwoArmsEnv(cubes=2, grid=4, p=0.5)
    pol = CpSatReplanner(env.domain)
    ep = run_episode(env, pol, seed=1, keep=True)
    assert ep.success and ep.extras["failures"] > 0 and pol.solves > 1


def test_baselines_differ_from_the_expert_as_designed() -> None:
    env = TwoArmsEnv(cubes=6, grid=10, p=0.2)
    ep = run_episode(env, one_arm_at_a_time(env.domain), seed=0, keep=True)
    assert ep.success and all(Op.WAIT in (a.kind, b.kind) for a, b in ep.actions)
    dom = env.domain
    ep = run_episode(env, nearest_arm(dom), seed=0, keep=True)
    assert ep.success
    for s, (left, right) in zip(ep.states, ep.actions, strict=False):
        for arm, act in ((0, left), (1, right)):
            if act.kind is Op.PICK and act.cube is not None:
                p = s.positions[act.cube]
                assert p is not None
                goal = ep.task.goal[act.cube]
                mine = dom.nearest_arm(p) == arm
                handed = dom.in_band(p) and not dom.reaches(1 - arm, goal)
                assert mine or handed


def test_replanner_needs_a_task() -> None:
    env = TwoArmsEnv(cubes=2, grid=4)
    obs, _ = env.reset(seed=0)
    with pytest.raises(NeuroplannerError, match="reset"):
        CpSatReplanner(env.domain).act(obs)
