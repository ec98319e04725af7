"""The atoms encoder, the blocksworld policy and its checkpoints (tiny data; nothing timed)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import (
    AtomConfig,
    AtomNet,
    NumpyAtomNet,
    encode_atoms,
    longest_chain,
    pack,
)
from neuroplanner.networks.atoms_stacking import GoalArrays, encode, schema_of, stack_graph
from neuroplanner.online.stacking import StackPolicy, load_stack_policy
from neuroplanner.training.stacking import (
    WEIGHTS,
    StackTrainConfig,
    load,
    save,
    train,
)
from neuroplanner.training.stacking_tasks import tower_probe
from neuroplanner.world.stacking.expert import expert_plan
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.state import (
    TABLE,
    Op,
    StackState,
    StackTask,
    applicable_actions,
    apply,
    block_names,
    is_goal,
)

TINY = StackTrainConfig(
    seed=3,
    max_blocks=6,
    expert_episodes=4,
    random_states=10,
    dagger_rounds=1,
    dagger_episodes=2,
    steps=3,
    batch=4,
    hidden=8,
    msg_hidden=8,
)


def _tasks(k: int, seed: int, n_max: int = 25) -> list[StackTask]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(k):
        t = random_task(int(rng.integers(1, n_max)), rng, partial=0.5 if i % 2 else 0.0)
        out.append(replace(t, init=random_state(t.n, rng)))
    return out


def test_numpy_equals_torch() -> None:
    torch.manual_seed(0)
    net = AtomNet(AtomConfig(hidden=8, msg_hidden=12))
    fast = NumpyAtomNet(net)
    for task in _tasks(6, 1):
        acts = applicable_actions(task.init)
        cands = [schema_of(net.cfg, a) for a in acts]
        g = encode(net.cfg, task, task.init)
        p, where = pack([g], [cands], net.cfg)
        with torch.no_grad():
            lt, dt = net(p)
        ln, dn = fast.logits(g, cands)
        want = np.array([float(lt[s][r]) for s, r in where[0]])
        np.testing.assert_allclose(ln, want, rtol=1e-4, atol=1e-5)
        assert dn == pytest.approx(float(dt[0]), abs=1e-5)


def test_array_graph_equals_atoms_graph() -> None:
    cfg = AtomConfig()
    for task in _tasks(40, 2):
        a, b = encode(cfg, task, task.init), stack_graph(cfg, task, task.init, GoalArrays(task))
        assert a.rounds == b.rounds
        np.testing.assert_array_equal(a.unary, b.unary)
        np.testing.assert_array_equal(a.nullary, b.nullary)
        for (s1, d1), (s2, d2) in zip(a.edges, b.edges, strict=True):
            assert sorted(zip(s1.tolist(), d1.tolist(), strict=True)) == sorted(
                zip(s2.tolist(), d2.tolist(), strict=True)
            )


def test_rounds_grow_with_the_tallest_tower() -> None:
    cfg = AtomConfig(extra_rounds=4)
    n = 600
    task = StackTask(
        block_names(n),
        StackState.from_towers(n, [list(range(n))]),
        tuple([TABLE] * n),
    )
    assert stack_graph(cfg, task, task.init, GoalArrays(task)).rounds == n - 1 + 4
    assert longest_chain(3, np.array([0, 1, 2]), np.array([1, 2, 0])) == 3  # a cycle: n


def test_unknown_atoms_are_refused() -> None:
    cfg = AtomConfig()
    with pytest.raises(NeuroplannerError, match="no predicate"):
        encode_atoms(cfg, ["a"], [("above", "a", "a")], [])
    with pytest.raises(NeuroplannerError, match="unknown object"):
        encode_atoms(cfg, ["a"], [("clear", "b")], [])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[AtomNet, AtomNet, dict]:
    """Two trainings of the tiny config (the same seed)."""
    net1, _ = train(TINY, log=lambda _s: None)
    net2, rec = train(TINY, log=lambda _s: None)
    return net1, net2, rec


def test_training_is_deterministic_and_the_checkpoint_round_trips(
    tiny: tuple[AtomNet, AtomNet, dict], tmp_path: Path
) -> None:
    net1, net2, rec = tiny
    for k, v in net1.state_dict().items():
        assert torch.equal(v, net2.state_dict()[k])
    save(tmp_path / "m", net1, TINY, rec)
    save(tmp_path / "m2", net2, TINY, rec)
    assert (tmp_path / "m" / WEIGHTS).read_bytes() == (tmp_path / "m2" / WEIGHTS).read_bytes()
    net3, meta = load(tmp_path / "m")
    assert meta["task"] == "blocksworld" and meta["provenance"]["seed"] == TINY.seed
    assert json.loads((tmp_path / "m" / "config.json").read_text())["design"] == "atoms"
    for k, v in net1.state_dict().items():
        assert torch.equal(v, net3.state_dict()[k])
    pol = load_stack_policy(tmp_path / "m")
    task = _tasks(1, 4, 6)[0]
    pol.reset(task)
    assert pol.act(task.init) in applicable_actions(task.init) or is_goal(task, task.init)


def _corrupt(path: Path, how: str) -> None:
    f = path / WEIGHTS
    from safetensors import safe_open

    with safe_open(str(f), framework="pt") as h:
        meta = h.metadata()
    t = load_file(str(f))
    k = sorted(t)[0]
    if how == "nan":
        t[k] = t[k].clone()
        t[k].view(-1)[0] = float("nan")
    else:
        t[k] = torch.zeros(*t[k].shape, 2)
    save_file(t, str(f), metadata=meta)


@pytest.mark.parametrize(("how", "msg"), [("nan", "NaN or inf"), ("shape", "has shape")])
def test_bad_checkpoints_are_refused(
    tiny: tuple[AtomNet, AtomNet, dict], tmp_path: Path, how: str, msg: str
) -> None:
    save(tmp_path / "m", tiny[0], TINY, tiny[2])
    _corrupt(tmp_path / "m", how)
    with pytest.raises(NeuroplannerError, match=msg):
        load(tmp_path / "m")
    with pytest.raises(NeuroplannerError, match="holds no blocksworld model"):
        load(tmp_path / "nowhere")


def test_policy_contract_and_done_shield() -> None:
    torch.manual_seed(1)
    net = AtomNet(AtomConfig(hidden=8, msg_hidden=8))
    with torch.no_grad():
        last = net.done[2]
        assert isinstance(last, torch.nn.Linear)
        last.bias.fill_(100.0)  # a network that always says done
    pol = StackPolicy(NumpyAtomNet(net), {})
    assert pol.name == "atoms"
    with pytest.raises(NeuroplannerError, match="before reset"):
        pol.act(StackState((TABLE,)))
    for task in _tasks(5, 5, 8):
        if is_goal(task, task.init):
            continue
        pol.reset(task)
        a = pol.act({"state": task.init})
        assert a.op != Op.DONE and a in applicable_actions(task.init)
        assert pol.vetoed == 1
        assert pol.act_batch([task.init]) == [a]


def test_shipped_model_solves_unseen_sizes_like_the_expert() -> None:
    pol = load_stack_policy("blocksworld")
    rng = np.random.default_rng(20_000)
    for n in (8, 40):
        task = random_task(n, rng)
        pol.reset(task)
        s, k = task.init, 0
        while not is_goal(task, s) and k < 4 * n + 20:
            s = apply(s, pol.act(s))
            k += 1
        assert is_goal(task, s)
        assert k <= 1.1 * len(expert_plan(task, task.init)) + 2


def test_tower_tasks_are_tall_and_legal() -> None:
    from neuroplanner.training.stacking_tasks import tower_task

    rng = np.random.default_rng(7)
    for _ in range(20):
        t = tower_task(12, rng)
        assert sum(g == TABLE for g in t.goal) == 1  # one goal tower
        assert max(len(x) for x in t.init.towers()) >= 9


def test_shipped_model_sees_a_deep_swap() -> None:
    """Two towers of 60 that differ only at their bottom: the right first move differs."""
    pol = load_stack_policy("blocksworld")
    for case, (task, want) in tower_probe(60).items():
        pol.reset(task)
        a = pol.act(task.init)
        got = "done" if a.op == Op.DONE else f"{a.op.name.lower()} {a.block}"
        assert got == want, case


def test_loop_guard_never_steps_back_into_a_seen_state_when_it_can_avoid_it() -> None:
    torch.manual_seed(2)
    pol = StackPolicy(NumpyAtomNet(AtomNet(AtomConfig(hidden=8, msg_hidden=8))), {})
    task = random_task(7, np.random.default_rng(9))
    pol.reset(task)
    s, seen = task.init, set()
    for _ in range(40):
        seen.add(s.below)
        a = pol.act(s)
        if a.op == Op.DONE:
            break
        nxt = apply(s, a)
        if nxt.below in seen:
            assert all(apply(s, b).below in seen for b in applicable_actions(s))
        s = nxt
    assert len(seen) > 5


def test_ipc_share_draws_the_ipc_procedure() -> None:
    from neuroplanner.training.stacking import _draw_task

    cfg = replace(TINY, ipc_share=1.0, tower_share=0.0, min_blocks=20, max_blocks=30)
    rng = np.random.default_rng(6)
    tasks = [_draw_task(cfg, rng) for _ in range(30)]
    assert all(t.init.held is None and None not in t.goal for t in tasks)  # IPC: arm empty
    # break probability 0.1: about n / 10 towers, far fewer than random_task's mixture
    towers = np.mean([sum(b == TABLE for b in t.init.below) / t.n for t in tasks])
    assert 0.04 < towers < 0.2
    short = replace(cfg, ipc_break=0.4)  # many short towers
    rng = np.random.default_rng(6)
    tasks = [_draw_task(short, rng) for _ in range(30)]
    assert np.mean([sum(b == TABLE for b in t.init.below) / t.n for t in tasks]) > 0.3
    with pytest.raises(NeuroplannerError):
        replace(TINY, ipc_break=0.0)
    with pytest.raises(NeuroplannerError):
        replace(TINY, dagger_min_blocks=31)


def test_breaker_rank_keeps_the_breakers_that_hit_most_cycles() -> None:
    from neuroplanner.training.stacking import label
    from neuroplanner.world.stacking.expert import unlock_depth
    from neuroplanner.world.stacking.hitting import breakers_of, cycle_hits

    # no constructive move; lifting block 0 or block 1 to the table costs the expert the same
    # plan length, but 0 breaks 4 of the cycles found and 1 only 1
    task = StackTask(
        block_names(7),
        StackState((3, 6, TABLE, 4, TABLE, TABLE, 2)),
        (5, 0, 6, TABLE, 3, 2, 4),
    )
    s = task.init
    assert breakers_of(task, s) == [0, 1]
    hits = cycle_hits(task, s)
    assert (hits[0], hits[1]) == (4, 1)
    acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
    lift = {a.block: i for i, a in enumerate(acts) if a.op is Op.UNSTACK}
    plain = label(replace(TINY, breaker_rank=""), TINY.model, task, s, 0).pos
    ranked = label(replace(TINY, breaker_rank="cycles"), TINY.model, task, s, 0).pos
    assert plain[lift[0]] and plain[lift[1]]
    assert ranked[lift[0]] and not ranked[lift[1]]
    assert not (ranked & ~plain).any()  # it only ever drops positives
    # lifting 0 opens a constructive move at once, lifting 1 never does; both are in the
    # expert's hitting set, so "hitting" keeps both
    assert (unlock_depth(task, s, 0), unlock_depth(task, s, 1)) == (1, 10**9)
    near = label(replace(TINY, breaker_rank="unlock"), TINY.model, task, s, 0).pos
    assert near[lift[0]] and not near[lift[1]]
    both = label(replace(TINY, breaker_rank="hitting"), TINY.model, task, s, 0).pos
    assert (both == plain).all()
    # either lift lowers the fractional hitting set from 2 to 1: "lp" keeps both too
    assert (label(replace(TINY, breaker_rank="lp"), TINY.model, task, s, 0).pos == plain).all()
    with pytest.raises(NeuroplannerError):
        replace(TINY, breaker_rank="most")
