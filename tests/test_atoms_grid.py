"""The grid rearrangement as ground atoms for the generic atoms encoder (tiny data, no timing)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import AtomNet
from neuroplanner.networks.atoms_grid import (
    GRID_ATOMS,
    PICK,
    atoms,
    candidates,
    encode,
    grid_graph,
)
from neuroplanner.online.atoms_grid import AtomsGridPolicy, load_atoms_grid_policy
from neuroplanner.training.atoms_grid import (
    WEIGHTS,
    AtomsGridConfig,
    cell,
    cells_of,
    label,
    load,
    save,
    train,
)
from neuroplanner.world.domain import DONE, Domain, Primitive, State, Task, pick, place
from neuroplanner.world.rearrange import is_optimal, random_state, random_task

TINY = AtomsGridConfig(
    grid=4,
    cubes=(1, 2),
    random_states=40,
    expert_episodes=4,
    dagger_rounds=1,
    dagger_episodes=2,
    steps=3,
    batch=4,
)


def _draws(k: int, seed: int = 0) -> list[tuple[Domain, Task, State]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        g = int(rng.integers(3, 6))
        n = int(rng.integers(1, 6))
        d = Domain(g)
        out.append((d, random_task(d, n, rng), random_state(d, n, rng)))
    return out


def _cells(d: Domain, t: Task, s: State) -> tuple[np.ndarray, int, np.ndarray]:
    pos, held = cells_of(s, d.grid)
    return pos, held, np.array([cell(p, d.grid) for p in t.goal], np.int64)


def test_grid_graph_is_the_generic_encoding_of_the_atoms() -> None:
    for d, t, s in _draws(30):
        pos, held, goal = _cells(d, t, s)
        a = encode(GRID_ATOMS, d.grid, pos, held, goal)
        b = grid_graph(GRID_ATOMS, d.grid, pos, held, goal)
        assert (a.n, a.rounds, a.unique) == (b.n, b.rounds, b.unique)
        assert np.array_equal(a.unary, b.unary) and np.array_equal(a.nullary, b.nullary)
        for (s1, d1), (s2, d2) in zip(a.edges, b.edges, strict=True):
            assert sorted(zip(s1.tolist(), d1.tolist(), strict=True)) == sorted(
                zip(s2.tolist(), d2.tolist(), strict=True)
            )


def test_every_relation_is_one_hop_so_rounds_do_not_grow_with_n() -> None:
    for d, t, s in _draws(10, seed=1):
        pos, held, goal = _cells(d, t, s)
        assert encode(GRID_ATOMS, d.grid, pos, held, goal).rounds == 1 + GRID_ATOMS.extra_rounds


def test_atoms_name_every_cell_free_or_taken() -> None:
    pos, goal = np.array([0, -1]), np.array([3, 0])
    state, goals = atoms(2, 2, pos, 1, goal)
    assert ("at", "cube0", "cell0_0") in state and ("holding", "cube1") in state
    assert {a[1] for a in state if a[0] == "free"} == {"cell0_1", "cell1_0", "cell1_1"}
    assert ("handempty",) not in state and ("handempty",) in goals
    assert ("at", "cube0", "cell1_1") in goals


def test_labels_are_exactly_the_optimal_actions() -> None:
    for d, t, s in _draws(40, seed=2):
        pos, held, goal = _cells(d, t, s)
        dec = label(d, t, s)
        n = t.n_cubes
        for (schema, (obj,)), right in zip(
            candidates(n, d.grid, pos, held), dec.label[:-1], strict=True
        ):
            if schema == PICK:
                act = pick(obj)
            else:
                act = place(float((obj - n) // d.grid), float((obj - n) % d.grid))
            assert is_optimal(d, t, s, act) == bool(right), (t, s, act)
        assert bool(dec.label[-1]) == is_optimal(d, t, s, DONE)


def test_training_is_deterministic_and_the_model_reloads(tmp_path: Path) -> None:
    net, rec = train(TINY, log=lambda _: None)
    net2, _ = train(TINY, log=lambda _: None)
    sd, sd2 = net.state_dict(), net2.state_dict()
    assert all(bool((sd[k] == sd2[k]).all()) for k in sd)
    assert len(rec["phases"]) == 2
    save(tmp_path / "m", net, TINY, rec)
    back, meta = load(tmp_path / "m")
    assert meta["train"]["grid"] == 4
    assert all(bool((back.state_dict()[k] == sd[k]).all()) for k in sd)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / WEIGHTS).write_bytes(b"not a model")
    with pytest.raises(NeuroplannerError):
        load(tmp_path / "bad")


def test_policy_meets_the_contract_on_any_grid() -> None:
    pol = AtomsGridPolicy(AtomNet(GRID_ATOMS), Domain(6))
    assert pol.name == "atoms"
    with pytest.raises(NeuroplannerError):
        pol.act(State(((0.0, 0.0),)))
    rng = np.random.default_rng(3)
    d = Domain(6)
    t = random_task(d, 5, rng)
    pol.reset(t)
    a = pol.act(t.initial_state)
    assert a.kind in (Primitive.PICK, Primitive.DONE)
    held = State((None, *t.initial_state.positions[1:]), 0)
    b = pol.act(held)
    assert b.kind is Primitive.DONE or (b.target is not None and d.inapplicable(held, b) is None)


def test_loader_refuses_a_folder_without_a_model(tmp_path: Path) -> None:
    with pytest.raises(NeuroplannerError):
        load_atoms_grid_policy(tmp_path)


def test_the_shipped_model_loads_by_name_and_solves_a_small_table() -> None:
    from neuroplanner.online.loader import load_policy
    from neuroplanner.world import harness
    from neuroplanner.world.rearrange_env import RearrangeEnv

    pol = load_policy("rearrange-atoms", grid=5)
    assert isinstance(pol, AtomsGridPolicy) and pol.domain.grid == 5
    env = RearrangeEnv(cubes=3, grid=5, p=0.2)
    rec = harness.run_episode(env, pol, 7, view=lambda e, o, i: e.unwrapped.state)
    assert rec.success
