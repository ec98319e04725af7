"""The continuous-domain rearrangement planner: labels, numpy = torch, the shipped model in
closed loop under failures, determinism, and the user errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from neuroplanner.cli import main
from neuroplanner.data.rearrange import action_of, positions_of
from neuroplanner.data.rearrange_continuous import (
    clabel_mask,
    cpack,
    cspec_of,
    lattice,
    random_cstate,
    train_task,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation import rearrange_continuous as C
from neuroplanner.networks.relational_continuous import ContConfig, ContinuousNet, NumpyContinuous
from neuroplanner.online.loop import run_episode
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.training.rearrange import RearrangeConfig, load, train
from neuroplanner.world.domain import Domain, State
from neuroplanner.world.rearrange import check_state, check_task, is_optimal, random_task
from neuroplanner.world.rearrange_env import RearrangeEnv

MODEL = Path(__file__).resolve().parents[1] / "models" / "rearrange-continuous"
D = Domain(10, continuous=True)
TINY = RearrangeConfig(
    design="continuous",
    random_states=200,
    expert_episodes=10,
    dagger_rounds=1,
    dagger_episodes=5,
    steps=10,
    batch=32,
    hidden=8,
)


def test_labels_are_the_expert_rule_on_every_candidate():
    rng = np.random.default_rng(1)
    held = 0
    for k in range(150):
        task = train_task(D, int(rng.integers(1, 9)), rng)
        check_task(D, task)
        st = random_cstate(D, task, rng)
        check_state(D, task, st)
        pts = lattice(D)
        spec = cspec_of(D, task, pts[rng.choice(len(pts), 8, replace=False)])
        mask = clabel_mask(D, task, st, spec)
        n = task.n_cubes
        for i, m in enumerate(mask):
            valid = i <= n or spec.cand_valid[i - n - 1]
            assert m == (valid and is_optimal(D, task, st, action_of(spec, i))), (k, i)
        held += st.held is not None
    assert 40 < held < 110  # both hands occur


def test_numpy_path_equals_torch_network():
    torch.manual_seed(0)
    net = ContinuousNet(ContConfig(hidden=16)).eval()
    fast = NumpyContinuous(net)
    rng = np.random.default_rng(2)
    for _ in range(40):
        task = train_task(D, int(rng.integers(1, 9)), rng)
        st = random_cstate(D, task, rng)
        spec = cspec_of(D, task)
        x = {k: torch.from_numpy(v) for k, v in cpack([spec], [st], task.n_cubes).items()}
        with torch.no_grad():
            ref = net(x)[0][0].double().numpy()
        pos, h = positions_of(st)
        got = fast.logits(pos, h, spec.goal, spec.buffer, spec.cand, spec.cand_valid, spec.tol)
        np.testing.assert_allclose(got, ref, atol=1e-5)


def test_same_seed_same_weights():
    a, _ = train(TINY, log=lambda s: None)
    b, _ = train(TINY, log=lambda s: None)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)


def test_shipped_model_solves_continuous_episodes_under_failures():
    planner = load_rearrange_planner(MODEL)
    assert planner.domain.continuous and planner.cfast is not None
    env = RearrangeEnv(cubes=8, grid=10, p=0.45, q=0.05, continuous=True)
    failures = 0
    for seed in range(4):
        ep = run_episode(planner, env, seed=seed)
        assert ep.success and ep.inapplicable == 0, seed
        failures += ep.failures
        ok = [
            is_optimal(env.domain, ep.task, s, a)
            for s, a in zip(ep.states, ep.actions, strict=False)
        ]
        assert sum(ok) >= len(ok) - 1  # the expert's rule accepts (almost) every decision
    assert failures > 20  # they really were recovered from


def test_dict_observation_gives_the_same_applicable_action():
    planner = load_rearrange_planner(MODEL)
    rng = np.random.default_rng(3)
    task = random_task(D, 16, rng)
    planner.reset(task)
    st = random_cstate(D, task, rng)
    st = State(st.positions, st.held)
    a = planner.act(st)
    assert D.applicable(st, a)
    assert planner.act({"positions": list(st.positions), "held": st.held}) == a


def test_bad_input_is_a_clear_error():
    with pytest.raises(NeuroplannerError, match="continuous domain only"):
        load_rearrange_planner(MODEL, continuous=False)
    planner = load_rearrange_planner(MODEL)
    with pytest.raises(NeuroplannerError, match="reset"):
        planner.act(State(((0.1, 0.1),), None))
    task = random_task(D, 3, np.random.default_rng(0))
    with pytest.raises(NeuroplannerError, match="continuous domain only"):
        planner.reset(task, Domain(10))
    planner.reset(task)
    with pytest.raises(NeuroplannerError, match="cubes"):
        planner.act(State(((0.1, 0.1),), None))
    with pytest.raises(NeuroplannerError, match="grid model"):
        C.make_policy("models/rearrange", 10)
    with pytest.raises(NeuroplannerError, match="episodes"):
        C.continuous_condition(4, episodes=0)
    net, meta = load(MODEL)
    assert meta["model"]["design"] == "continuous" and meta["train"]["grid"] == 10


def test_rollout_cli_continuous(capsys: pytest.CaptureFixture) -> None:
    argv = ["rollout", "models/rearrange-continuous", "--cubes", "4", "--p", "0.2"]
    rc = main([*argv, "--episodes", "3", "--json"])
    rec = json.loads(capsys.readouterr().out)
    assert rc == 0 and rec["domain"] == "continuous" and rec["episodes"] == 3
    assert rec["success"] == 100.0 and rec["steps_over_expert"] is not None
    rc = main(["rollout", "models/rearrange", "--continuous", "--cubes", "2", "--episodes", "1"])
    assert rc == 2
    assert "continuous model" in capsys.readouterr().err


def test_batched_torch_decisions_equal_batch_one_numpy_decisions():
    planner = load_rearrange_planner(MODEL)
    rng = np.random.default_rng(4)
    tasks = [random_task(D, int(rng.integers(1, 9)), rng) for _ in range(12)]
    states = [random_cstate(D, t, rng) for t in tasks]
    batched = planner.act_batch(tasks, states)  # the torch network, rows of mixed N
    for t, s, a in zip(tasks, states, batched, strict=True):
        planner.reset(t)
        assert planner.act(s) == a  # the numpy path, one row
