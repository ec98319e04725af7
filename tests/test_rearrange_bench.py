"""The harness's fast path for the learned planner, and crowded tables.

The signature table (networks.relational_table) must give the relational network's logits, and
a small table of closed-loop results must come out the same through it, through the
planner's ``decide_cells`` and through one scalar planner per episode. On crowded tables the
planner must stay optimal in every state (online.crowded).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from neuroplanner.data.rearrange import candidate_cells
from neuroplanner.evaluation import rearrange as R
from neuroplanner.networks.relational import NumpyRelational, RearrangeNet, RelConfig, first_best
from neuroplanner.networks.relational_table import SignatureTable
from neuroplanner.online.crowded import crowded_place
from neuroplanner.online.rearrange import RearrangePlanner, load_rearrange_planner

MODEL = Path(__file__).resolve().parents[1] / "models" / "rearrange"
shipped = pytest.mark.skipif(not (MODEL / "weights.safetensors").exists(), reason="no model")


def _planner(seed: int) -> RearrangePlanner:
    torch.manual_seed(seed)
    net = RearrangeNet(RelConfig(hidden=16))
    return RearrangePlanner(net, {"model": net.cfg.to_dict(), "train": {"grid": 10}})


def _states(n: int, g: int, count: int, seed: int) -> tuple[R.TaskBatch, R.StateBatch]:
    rng = np.random.default_rng(seed)
    tasks = R.random_tasks(n, g, count, rng)
    return tasks, R.random_states(tasks, rng, rng.random(count) < 0.5, rng.random(count) < 0.6)


@pytest.mark.parametrize(("n", "g"), [(1, 3), (2, 10), (7, 3), (8, 3), (15, 4), (40, 7), (90, 12)])
def test_signature_table_gives_the_networks_logits(n, g):
    for seed in (0, 1):
        fast = NumpyRelational(_planner(seed).net)
        tasks, st = _states(n, g, 400, seed + n)
        want, cand = fast.grid_logits(st.pos, st.held, tasks.goal, tasks.buffer, g)
        got, cand2 = SignatureTable(fast).grid_logits(st.pos, st.held, tasks.goal, tasks.buffer, g)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        assert (first_best(got) == first_best(want)).all()
        assert (cand == cand2).all() and (
            candidate_cells(tasks.goal, tasks.buffer, g) == cand
        ).all()


def _scalar(planner: RearrangePlanner) -> R.RowPolicy:
    """One fresh planner per episode, batch-1 ``act`` through the network's grid_logits."""
    net, meta = planner.net, planner.meta
    return R.RowPolicy(
        "scalar", lambda dom: R.PlannerPolicy(RearrangePlanner(net, meta), "").bound(dom)
    )


def _strip(rows: list[dict]) -> list[dict]:
    drop = {"planner", "seconds", "policy_seconds"}
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


@pytest.mark.parametrize("shipped_model", [False, True])
def test_a_small_table_is_the_same_through_every_path(shipped_model):
    if shipped_model and not (MODEL / "weights.safetensors").exists():
        pytest.skip("no model")
    pl = load_rearrange_planner(MODEL) if shipped_model else _planner(3)
    conds = [  # an untrained net runs to the step budget: fewer, smaller episodes
        R.grid_condition(2, 10, 0.45, 0.05, 12 if shipped_model else 6),
        R.grid_condition(8, 10, 0.2, 0.05, 6)
        if shipped_model
        else R.grid_condition(4, 10, 0.2, 0.05, 3),
        R.grid_condition(7, 3, 0.45, 0.05, 6 if shipped_model else 2),
        *([R.grid_condition(15, 4, 0.2, 0.0, 4)] if shipped_model else []),
    ]
    paths = {
        "table": lambda c: R.PlannerPolicy(pl, "t"),
        "decide_cells": lambda c: R.PlannerPolicy(pl, "d", table=False),
        "scalar": lambda c: _scalar(pl),
    }
    tables = {k: _strip(R.build_table([R.Entry(k, mk)], conds)) for k, mk in paths.items()}
    assert tables["table"] == tables["decide_cells"] == tables["scalar"]
    if shipped_model:
        assert all(r["success"] == 100.0 for r in tables["table"])


@shipped
@pytest.mark.parametrize(("n", "g"), [(7, 3), (8, 3), (14, 4), (15, 4), (23, 5), (60, 8)])
def test_shipped_planner_is_optimal_in_every_crowded_state(n, g):
    """Random legal states of crowded tables, half with a cube in the gripper: every decision
    is optimal, through the harness's table path and the planner's own decide_cells."""
    pl = load_rearrange_planner(MODEL)
    tasks, st = _states(n, g, 2000, 100 + n)
    occ = R.occupancy(st.pos, g * g)
    for pol in (R.PlannerPolicy(pl, "t"), R.PlannerPolicy(pl, "d", table=False)):
        pol.reset_batch(tasks)
        acts = pol.act_batch(st, np.arange(tasks.episodes))
        assert R.optimal_mask(tasks, st, acts, occ).all()


def test_crowded_place_only_where_no_candidate_can_take_the_held_cube():
    g = 8
    tasks, st = _states(60, g, 3000, 7)
    cand = candidate_cells(tasks.goal, tasks.buffer, g)
    got = crowded_place(tasks.goal, tasks.buffer, st.pos, st.held, cand, g)
    occ = R.occupancy(st.pos, g * g)
    for e in range(tasks.episodes):
        h = st.held[e]
        goals = set(tasks.goal[e].tolist())
        free = {c for c in range(g * g) if occ[e, c] < 0}
        free_ng = free - goals
        if h < 0 or occ[e, tasks.goal[e, h]] < 0 or free_ng & set(cand[e].tolist()):
            assert got[e] == -1
            continue
        assert got[e] in free  # a legal place...
        if free_ng:  # ...on a free non-goal cell when there is one anywhere
            assert got[e] in free_ng
    assert (got >= 0).any()


def _bench():
    import importlib.util
    import sys

    path = Path(__file__).parents[1] / "bench" / "bench_rearrange.py"
    spec = importlib.util.spec_from_file_location("bench_rearrange", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@shipped
def test_bench_latency_rows_interleave_planners_per_n_and_stop_a_slow_replanner():
    b = _bench()
    rows = b.latency_rows(
        str(MODEL), ("pyperplan",), sizes=(2, 4), replan_sizes=(2, 4), decisions=3, runs=1,
        replan_decisions=1, limit_s=1e-9,
    )  # fmt: skip
    who = [(r["planner"], r["n_cubes"]) for r in rows]
    # the learned planner at N = 2, then pyperplan at 2 (past the tiny limit: dropped), then 4
    assert who == [
        ("relational (rearrange)", 2),
        ("pyperplan-replan", 2),
        ("relational (rearrange)", 4),
    ]
    assert all(r["median_s"] > 0 and "load" in r for r in rows)
    md = b.latency_markdown(rows)
    assert md.count("\n") == 4 and "pyperplan-replan" in md


def test_bench_runs_each_replanner_condition_as_its_own_job():
    b = _bench()
    plan = b.Plan(None, replanners=("pyperplan", "fd"), replan_max_cubes=4, fd_max_cubes=2)
    conds = R.table_conditions(((2, 10), (4, 10), (8, 10)), (0.0, 0.2, 0.45), (0.0, 0.05), 10, 0)
    jobs = b._replan_jobs(plan, conds)
    got = sorted((conds[i].n_cubes, conds[i].p, name) for i, name in jobs)
    assert got == [
        (2, 0.2, "fd-replan"), (2, 0.2, "pyperplan-replan"), (2, 0.45, "fd-replan"),
        (2, 0.45, "pyperplan-replan"), (4, 0.2, "pyperplan-replan"), (4, 0.45, "pyperplan-replan"),
    ]  # fmt: skip
    assert all(conds[i].q == 0.05 for i, _ in jobs)
