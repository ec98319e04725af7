"""The object-centric rearrangement planner: labels, numpy paths, determinism, shipped model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from neuroplanner.data.rearrange import (
    action_of,
    label_mask,
    pack,
    random_state,
    spec_of,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.relational import (
    TIE,
    NumpyRelational,
    RearrangeNet,
    RelConfig,
)
from neuroplanner.networks.relational_certificate import certify
from neuroplanner.online.rearrange import RearrangePlanner, load_rearrange_planner
from neuroplanner.training.rearrange import (
    RearrangeConfig,
    decide,
    load,
    policy_of,
    rollout,
    save,
    train,
)
from neuroplanner.world.domain import DONE, Domain, Primitive, State
from neuroplanner.world.rearrange import is_optimal, optimal_actions, optimal_cost, random_task

MODEL = Path(__file__).resolve().parents[1] / "models" / "rearrange"
TINY = RearrangeConfig(
    random_states=300, expert_episodes=20, dagger_rounds=1, dagger_episodes=10, steps=20
)


def _net(design: str = "relational", seed: int = 0) -> RearrangeNet:
    torch.manual_seed(seed)
    return RearrangeNet(RelConfig(design=design, hidden=16))


def _meta(net: RearrangeNet) -> dict:
    return {"model": net.cfg.to_dict(), "train": {"grid": 10}}


def test_labels_are_exactly_the_optimal_actions():
    rng = np.random.default_rng(0)
    d = Domain(5)
    from neuroplanner.data.rearrange import cyclic_task, structured_state

    for k in range(200):
        task = (random_task, cyclic_task)[k % 2](d, int(rng.integers(1, 6)), rng)
        state = (random_state, structured_state)[k // 2 % 2](d, task, rng)
        spec = spec_of(d, task)
        mask = label_mask(d, task, state, spec)
        opt = optimal_actions(d, task, state)
        for k, right in enumerate(mask):
            a = action_of(spec, k)
            if a.kind is Primitive.PLACE and not spec.cand_valid[k - task.n_cubes - 1]:
                assert not right  # a cell off the table is never right
                continue
            want = is_optimal(d, task, state, a) if state.held is not None else a in opt
            assert right == want, (task, state, a)


def test_random_states_are_legal_and_cover_holding_and_buffer():
    rng = np.random.default_rng(1)
    d = Domain(10)
    held = on_buffer = 0
    for _ in range(400):
        task = random_task(d, 4, rng)
        s = random_state(d, task, rng)
        cells = [p for p in s.positions if p is not None]
        assert len(set(cells)) == len(cells)
        assert (s.held is None) == (len(cells) == 4)
        held += s.held is not None
        on_buffer += task.temp in cells
    assert 100 < held < 300 and on_buffer > 50


def test_structured_states_and_cyclic_tasks_are_legal_and_make_cycles():
    from neuroplanner.data.rearrange import cyclic_task, structured_state
    from neuroplanner.world.rearrange import check_task, structure

    rng = np.random.default_rng(5)
    d = Domain(6)
    long_cycles = 0
    for _ in range(300):
        task = cyclic_task(d, int(rng.integers(1, 6)), rng)
        check_task(d, task)
        s = structured_state(d, task, rng)
        cells = [p for p in s.positions if p is not None]
        assert len(set(cells)) == len(cells) and all(d.in_bounds(c) for c in cells)
        st = structure(d, task, s)
        long_cycles += s.held is None and not st.heads and any(len(c) > 2 for c in st.cycles)
    assert long_cycles > 10


@pytest.mark.parametrize("n", [1, 3, 17])
def test_numpy_path_equals_torch(n):
    net = _net()
    fast = NumpyRelational(net)
    rng = np.random.default_rng(n)
    d = Domain(12)
    task = random_task(d, n, rng)
    spec = spec_of(d, task)
    for _ in range(10):
        s = random_state(d, task, rng)
        x = {k: torch.from_numpy(v) for k, v in pack([spec], [s], n).items()}
        want = net(x)[0][0].detach().numpy()
        from neuroplanner.data.rearrange import positions_of

        pos, held = positions_of(s)
        got = fast.logits(pos, held, spec.goal, spec.buffer, spec.cand, spec.cand_valid, spec.tol)
        np.testing.assert_allclose(got, want, atol=1e-5)


def test_act_and_act_batch_agree_across_sizes():
    net = _net()
    pl = RearrangePlanner(net, _meta(net), Domain(16))
    rng = np.random.default_rng(2)
    tasks, states = [], []
    for n in (1, 2, 5, 40, 5):
        t = random_task(pl.domain, n, rng)
        tasks.append(t)
        states.append(random_state(pl.domain, t, rng))
    batch = pl.act_batch(tasks, states)
    for t, s, a in zip(tasks, states, batch, strict=True):
        pl.reset(t)
        assert pl.act(s) == a


def test_same_seed_same_weights(tmp_path):
    a, rec = train(TINY, log=lambda _: None)
    b, _ = train(TINY, log=lambda _: None)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)
    save(tmp_path / "m", a, TINY, rec)
    c, meta = load(tmp_path / "m")
    assert meta["train"]["seed"] == TINY.seed
    for va, vc in zip(a.state_dict().values(), c.state_dict().values(), strict=True):
        assert torch.equal(va, vc)


def test_load_refuses_a_directory_without_a_model(tmp_path):
    with pytest.raises(NeuroplannerError, match="no rearrangement model"):
        load(tmp_path)


def test_planner_takes_dicts_and_says_what_is_wrong():
    net = _net()
    pl = RearrangePlanner(net, _meta(net), Domain(10))
    task = random_task(pl.domain, 3, np.random.default_rng(3))
    with pytest.raises(NeuroplannerError, match="reset"):
        pl.act(task.initial_state)
    pl.reset(task)
    by_name = {"A": task.start[0], "B": task.start[1], "C": task.start[2], "held": None}
    by_index = {"positions": list(task.start), "held": None}
    assert pl.act(by_name) == pl.act(by_index) == pl.act(task.initial_state)
    with pytest.raises(NeuroplannerError, match="lacks cube C"):
        pl.act({"A": task.start[0], "B": task.start[1]})
    with pytest.raises(NeuroplannerError, match="exactly when held"):
        pl.act(State((None, task.start[1], task.start[2]), None))


def test_flat_baseline_takes_only_its_cube_count():
    cfg = RearrangeConfig(design="flat", cubes=(4,), **_tiny_fields())
    net, rec = train(cfg, log=lambda _: None)
    pl = RearrangePlanner(net, {"model": net.cfg.to_dict(), "train": {"grid": 10}})
    rng = np.random.default_rng(4)
    pl.reset(random_task(pl.domain, 4, rng))
    assert pl.act(pl.task.initial_state).kind in set(Primitive)
    with pytest.raises(NeuroplannerError, match="exactly 4 cubes"):
        pl.reset(random_task(pl.domain, 5, rng))


def _tiny_fields() -> dict:
    return {
        "random_states": 300,
        "expert_episodes": 20,
        "dagger_rounds": 1,
        "dagger_episodes": 10,
        "steps": 20,
    }


# --- the shipped model -------------------------------------------------------------------------
shipped = pytest.mark.skipif(not (MODEL / "weights.safetensors").exists(), reason="no model")


@shipped
def test_shipped_model_loads_by_bare_name():
    assert load_rearrange_planner("rearrange", grid=12).domain.grid == 12


@shipped
def test_shipped_model_is_certified_for_every_size():
    net, _ = load(MODEL)
    margins = certify(NumpyRelational(net))
    fallback = margins.pop("free goal > taken")  # only when no free non-goal cell is a candidate
    assert all(m > TIE for m in margins.values()), margins
    assert isinstance(fallback, float)


@shipped
@pytest.mark.parametrize(("n", "g"), [(2, 10), (8, 10), (40, 16)])
def test_shipped_model_is_optimal_without_failures(n, g):
    net, _ = load(MODEL)
    d = Domain(g)
    rng = np.random.default_rng(n)
    tasks = [random_task(d, n, rng) for _ in range(20)]
    eps = rollout(d, policy_of(net), tasks, 0.0, [np.random.default_rng(i) for i in range(20)])
    for t, ep in zip(tasks, eps, strict=True):
        assert ep.success and ep.steps == optimal_cost(d, t, t.initial_state)


@shipped
@pytest.mark.parametrize(("n", "g", "p", "q"), [(2, 10, 0.6, 0.0), (16, 10, 0.45, 0.05)])
def test_shipped_model_recovers_optimally_from_failures_and_disturbances(n, g, p, q):
    pl = load_rearrange_planner(MODEL, grid=g)
    d = pl.domain
    rng = np.random.default_rng(7)
    tasks = [random_task(d, n, rng) for _ in range(15)]
    eps = rollout(
        d,
        lambda ts, _, ss: pl.act_batch(ts, ss),
        tasks,
        p,
        [np.random.default_rng(i) for i in range(15)],
        q=q,
        keep_states=True,
    )
    assert all(e.success for e in eps)
    for ep in eps:  # every decision along the way is one of the optimal actions
        acts = pl.act_batch([ep.task] * len(ep.states), ep.states)
        assert all(is_optimal(d, ep.task, s, a) for s, a in zip(ep.states, acts, strict=True))


@shipped
def test_shipped_model_never_says_done_on_an_unsolved_table():
    pl = load_rearrange_planner(MODEL, grid=16)
    rng = np.random.default_rng(8)
    for n in (2, 8, 32):
        task = random_task(pl.domain, n, rng)
        pl.reset(task)
        for _ in range(200):
            s = random_state(pl.domain, task, rng)
            if not task.solved(s, pl.domain):
                assert pl.act(s) != DONE


@pytest.mark.parametrize("design", ["relational", "deepset"])
def test_every_design_decides_legal_kinds_at_any_size(design):
    net = _net(design)
    rng = np.random.default_rng(9)
    d = Domain(16)
    tasks = [random_task(d, n, rng) for n in (1, 4, 30)]
    states = [random_state(d, t, rng) for t in tasks]
    x = {
        k: torch.from_numpy(v) for k, v in pack([spec_of(d, t) for t in tasks], states, 30).items()
    }
    logits, _ = net(x)
    assert logits.shape == (3, 30 + 1 + 30 + 25)
    assert len(decide(net, [spec_of(d, t) for t in tasks], states)) == 3


def test_decide_handles_an_empty_batch():
    assert decide(_net(), [], []) == []


@pytest.mark.parametrize("n", [1, 2, 9, 60])
def test_grid_lookup_path_equals_pairwise_path(n):
    from neuroplanner.data.rearrange import positions_of

    fast = NumpyRelational(_net(seed=n))
    rng = np.random.default_rng(10 + n)
    d = Domain(9)
    tasks = [random_task(d, n, rng) for _ in range(6)]
    states = [random_state(d, t, rng) for t in tasks]
    cells = lambda ps: [-1 if p is None else int(p[0]) * 9 + int(p[1]) for p in ps]  # noqa: E731
    pos = np.array([cells(s.positions) for s in states])
    held = np.array([-1 if s.held is None else s.held for s in states])
    goal = np.array([cells(t.goal) for t in tasks])
    buf = np.array([cells([t.temp])[0] for t in tasks])
    got, cand = fast.grid_logits(pos, held, goal, buf, 9)
    for e, (t, s) in enumerate(zip(tasks, states, strict=True)):
        sp = spec_of(d, t)
        p_, h_ = positions_of(s)
        want = fast.dense(p_, h_, sp.goal, sp.buffer, sp.cand, sp.cand_valid, 0.5)
        np.testing.assert_allclose(got[e], want, atol=1e-9)
        assert cand[e].tolist() == [
            int(x) * 9 + int(y) if ok else -1
            for (x, y), ok in zip(sp.cand, sp.cand_valid, strict=True)
        ]
