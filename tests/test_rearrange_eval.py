"""The batched rearrangement harness: held to the scalar world and expert, and to itself."""

from __future__ import annotations

import json

import numpy as np
import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation import rearrange as R
from neuroplanner.evaluation.rollout import summarize_rollouts as swap_summarize
from neuroplanner.world.domain import DONE, Domain, State, pick, place
from neuroplanner.world.rearrange import (
    expert_action,
    is_optimal,
    optimal_cost,
    structure,
)
from neuroplanner.world.rearrange_env import ExpertPolicy
from neuroplanner.world.rearrange_vector import BatchWorld


def _random_cases(count: int, seed: int) -> list[tuple[int, object, State]]:
    """(grid, task, state) with random legal states, crowded grids included."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        g = int(rng.integers(3, 6))
        n = int(rng.integers(1, min(7, g * g - 1) + 1))
        task = R.random_tasks(n, g, 1, rng).task(0)  # random_task may find no buffer this crowded
        cells = rng.choice(g * g, size=n, replace=False)
        pos: list = [R.cell_pos(int(c), g) for c in cells]
        held = int(rng.integers(n)) if rng.random() < 0.5 else None
        if held is not None:
            pos[held] = None
        out.append((g, task, State(tuple(pos), held)))
    return out


def _one(g: int, task, state: State) -> tuple[R.TaskBatch, R.StateBatch, np.ndarray]:
    tb = R.tasks_from([task], g)
    pos = np.array([[R.pos_cell(p, g) for p in state.positions]], np.int64)
    held = np.array([-1 if state.held is None else state.held], np.int64)
    return tb, R.StateBatch(pos, held), R.occupancy(pos, g * g)


def test_batched_expert_matches_the_scalar_expert_on_random_legal_states() -> None:
    for g, task, state in _random_cases(400, seed=1):
        dom = Domain(g)
        tb, sb, occ = _one(g, task, state)
        assert R.expert_batch(tb, sb).action(0, g) == expert_action(dom, task, state)
        assert int(R.batch_optimal_cost(tb.goal, sb.pos, sb.held, occ)[0]) == optimal_cost(
            dom, task, state
        )
        s, ref = R.batch_structure(tb.goal, sb.pos, occ), structure(dom, task, state)
        assert set(np.flatnonzero(s.heads[0])) == set(ref.heads)
        assert set(np.flatnonzero(s.in_cycle[0])) == set(ref.in_cycles)
        assert int(s.n_cycles[0]) == len(ref.cycles)


def test_batched_optimality_matches_is_optimal_for_every_action() -> None:
    for g, task, state in _random_cases(120, seed=2):
        dom = Domain(g)
        tb, sb, occ = _one(g, task, state)
        n = task.n_cubes
        cands = [DONE, *(pick(i) for i in range(n))]
        cands += [place(float(x), float(y)) for x in range(g) for y in range(g)]
        acts = R.ActionBatch.of(cands, g)
        k = len(cands)
        many = R.TaskBatch(
            g, *(np.repeat(a, k, 0) for a in (tb.start, tb.goal, tb.buffer)), np.zeros(k, np.int64)
        )
        ms = R.StateBatch(np.repeat(sb.pos, k, 0), np.repeat(sb.held, k, 0))
        got = R.optimal_mask(many, ms, acts, np.repeat(occ, k, 0))
        want = [dom.applicable(state, a) and is_optimal(dom, task, state, a) for a in cands]
        assert got.tolist() == want


def test_draws_are_a_function_of_seed_and_index_only() -> None:
    seeds = np.array([5, 6, 7, 5])
    idx = np.array([0, 0, 3, 0])
    u = R.uniform(seeds, idx, 0)
    assert u[0] == u[3] and len(set(u[:3])) == 3
    assert R.uniform(seeds[2:3], idx[2:3], 0)[0] == u[2]  # the batch around a row is irrelevant
    assert (R.uniform(seeds, idx, 1) != u).all()
    big = R.uniform(np.arange(20_000), np.zeros(20_000), 0)
    assert 0.49 < big.mean() < 0.51 and big.min() >= 0.0 and big.max() < 1.0


@pytest.mark.parametrize(
    ("n", "g", "p", "q"), [(2, 10, 0.45, 0.0), (6, 4, 0.45, 0.1), (16, 10, 0.2, 0.05)]
)
def test_the_expert_always_succeeds_in_exactly_the_optimal_steps(
    n: int, g: int, p: float, q: float
) -> None:
    ep = R.run_condition(R.ExpertPolicy(), R.grid_condition(n, g, p, q, episodes=60))
    assert ep.success.all() and not ep.truncated.any()
    assert (ep.steps == ep.optimal_ref).all()  # optimal cost + what each failure/disturbance added
    assert ep.suboptimal.sum() == 0 and ep.inapplicable.sum() == 0
    if p:
        assert ep.failures.sum() > 0
    if q:
        assert ep.disturbances.sum() > 0


def test_scalar_expert_through_the_row_adapter_meets_the_same_draws() -> None:
    cond = R.grid_condition(5, 6, 0.45, 0.1, episodes=25)
    vec = R.run_condition(R.ExpertPolicy(), cond)
    row = R.run_condition(R.RowPolicy("scalar-expert", ExpertPolicy), cond)
    for f in ("success", "steps", "failures", "disturbances", "optimal_ref"):
        assert (getattr(vec, f) == getattr(row, f)).all(), f
    rec = R.summarize(row, vec)
    assert rec["steps_over_expert"] == 1.0 and rec["steps_over_optimal"] == 1.0


class _Detour:
    """The expert, except that once per episode it parks a cube that could go home."""

    name = "detour"

    def reset_batch(self, tasks: R.TaskBatch) -> None:
        self.tasks, self.spent = tasks, np.zeros(tasks.episodes, bool)

    def act_batch(self, states: R.StateBatch, rows: np.ndarray) -> R.ActionBatch:
        t = self.tasks.take(rows)
        a = R.expert_batch(t, states)
        occ = R.occupancy(states.pos, t.grid**2)
        home = (a.kind == R.PLACE) & (
            a.cell == t.goal[np.arange(len(rows)), np.maximum(states.held, 0)]
        )
        go = home & ~self.spent[rows] & (occ[np.arange(len(rows)), t.buffer] < 0)
        a.cell[go] = t.buffer[go]
        self.spent[rows[go]] = True
        return a


def test_a_wasted_move_shows_in_steps_over_expert_and_optimal() -> None:
    cond = R.grid_condition(4, 10, 0.0, 0.0, episodes=50)
    ex = R.run_condition(R.ExpertPolicy(), cond)
    ep = R.run_condition(_Detour(), cond)
    rec = R.summarize(ep, ex)
    assert ep.success.all()
    detoured = ep.suboptimal > 0
    assert detoured.sum() >= 45 and (ep.suboptimal <= 1).all()
    assert ((ep.steps - ex.steps)[detoured] == 2).all()  # park, then re-pick: two primitives
    assert ((ep.steps - ep.optimal_ref)[detoured] == 2).all()
    assert rec["steps_over_expert"] > 1.0 and rec["steps_over_optimal"] > 1.0


def test_a_planner_that_never_parks_fails_exactly_on_the_cycles() -> None:
    cond = R.grid_condition(4, 3, 0.0, 0.0, episodes=200)
    ep = R.run_condition(R.GreedyPolicy(), cond)
    dom = Domain(3)
    tasks = R.make_tasks(4, 3, 200, cond.seed)
    has_cycle = np.array(
        [
            bool(structure(dom, tasks.task(e), tasks.task(e).initial_state).cycles)
            for e in range(200)
        ]
    )
    assert 0 < has_cycle.sum() < 200
    assert (ep.success == ~has_cycle).all()
    assert (ep.done_unsolved == has_cycle).all()
    rec = R.summarize(ep)
    assert rec["ci_low"] < rec["success"] < rec["ci_high"]
    assert rec["done_unsolved"] == int(has_cycle.sum())
    assert len(rec["failing_traces"]) == min(3, int(has_cycle.sum())) and rec["failing_traces"][0][
        "listing"
    ].endswith("Done();")


class _Stuck:
    """Always Place while the hand is empty: inapplicable forever."""

    name = "stuck"

    def reset_batch(self, tasks: R.TaskBatch) -> None:
        pass

    def act_batch(self, states: R.StateBatch, rows: np.ndarray) -> R.ActionBatch:
        k = len(rows)
        return R.ActionBatch(np.full(k, R.PLACE), np.full(k, -1), np.zeros(k, np.int64))


def test_the_step_budget_is_20n_plus_100_and_ends_as_a_failure() -> None:
    cond = R.grid_condition(3, 5, 0.2, 0.0, episodes=4)
    ep = R.run_condition(_Stuck(), cond)
    assert cond.budget == 160
    assert (ep.steps == 160).all() and ep.truncated.all() and not ep.success.any()
    assert (ep.inapplicable == 160).all() and ep.failures.sum() == 0


def test_world_failures_follow_the_domain_rules() -> None:
    tasks = R.make_tasks(6, 4, 300, seed=3)
    pos, held = tasks.start.copy(), np.full(300, -1)
    occ = R.occupancy(pos, 16)
    world = BatchWorld(tasks, pos, held, occ)
    out = R.Episodes.empty(300)
    rows = np.arange(300)
    cost = R.batch_optimal_cost(tasks.goal, pos, held, occ)
    before = pos.copy()
    failed = world.step(
        rows,
        R.ActionBatch(np.full(300, R.PICK), np.zeros(300, np.int64), np.full(300, -1)),
        cost,
        np.zeros(300, np.int64),
        0.5,
        out,
    )
    assert 0 < len(failed) < 300
    assert (pos[failed] == before[failed]).all() and (held[failed] == -1).all()  # pick: nothing
    ok = np.setdiff1d(rows, failed)
    assert (held[ok] == 0).all() and (pos[ok, 0] == -1).all()
    target = np.where(occ[ok, 0] < 0, 0, np.argmax(occ[ok] < 0, 1))  # a free cell per row
    cost = R.batch_optimal_cost(tasks.goal[ok], pos[ok], held[ok], occ, ok)
    att = np.ones(300, np.int64)
    failed = world.step(
        ok,
        R.ActionBatch(np.full(len(ok), R.PLACE), np.full(len(ok), -1), target),
        cost,
        att,
        0.5,
        out,
    )
    assert 0 < len(failed) < len(ok)
    where = {int(r): int(c) for r, c in zip(ok, target, strict=True)}
    for r in ok:
        landed = int(pos[r, 0])
        assert landed >= 0 and held[r] == -1
        assert (landed != where[int(r)]) == (r in failed)  # a failed place lands elsewhere
        assert (R.occupancy(pos[r : r + 1], 16) == occ[r]).all()  # one cube per cell, in sync


def test_same_seed_gives_the_same_record_and_the_record_keeps_rollout_keys() -> None:
    cond = R.grid_condition(8, 10, 0.2, 0.05, episodes=30)
    ex = R.run_condition(R.ExpertPolicy(), cond)
    a = R.summarize(R.run_condition(R.GreedyPolicy(), cond), ex)
    b = R.summarize(R.run_condition(R.GreedyPolicy(), cond), ex)
    for rec in (a, b):
        rec.pop("seconds"), rec.pop("policy_seconds")
    assert json.dumps(a) == json.dumps(b)
    from neuroplanner.evaluation.rollout import EpisodeRecord

    swap_keys = set(swap_summarize([EpisodeRecord(True, 7, 7, 0, 0)], 0))
    assert swap_keys <= set(a)


def test_swap_condition_uses_the_thesis_task() -> None:
    tasks = R.make_tasks(2, 10, 20, R.EVAL_SEED, kind="swap")
    assert (tasks.goal == tasks.start[:, ::-1]).all()
    ep = R.run_condition(R.ExpertPolicy(), R.grid_condition(2, 10, 0.6, 0.0, 200, task="swap"))
    assert ep.success.all()
    with pytest.raises(NeuroplannerError):
        R.make_tasks(3, 10, 2, 0, kind="swap")


def test_bad_conditions_are_user_errors() -> None:
    with pytest.raises(NeuroplannerError):
        R.grid_condition(4, 10, p=1.0)
    with pytest.raises(NeuroplannerError):
        R.grid_condition(9, 3)
    with pytest.raises(NeuroplannerError):
        R.grid_condition(0, 10)


def test_done_scan_counts_premature_dones() -> None:
    ok = R.done_scan(R.ExpertPolicy(), 8, 10, states=4000, chunk=1500)
    assert ok["states"] == 4000 and ok["done_unsolved"] == 0 and ok["optimal"] == 4000
    assert 0 < ok["hand_empty_unsolved"] < ok["unsolved"]
    bad = R.done_scan(R.GreedyPolicy(), 8, 3, states=4000, chunk=1500)  # full: cycles only
    assert bad["done_unsolved"] > 0 and bad["done_hand_empty_unsolved"] == bad["done_unsolved"]
    assert bad["optimal_pct"] < 100


def test_random_states_are_legal_and_reach_near_the_goal() -> None:
    rng = np.random.default_rng(0)
    tasks = R.random_tasks(8, 5, 500, rng)
    assert not (tasks.goal == tasks.buffer[:, None]).any()
    assert not (tasks.start == tasks.buffer[:, None]).any()
    near = np.arange(500) < 250
    st = R.random_states(tasks, rng, near, np.arange(500) % 2 == 0)
    for e in range(500):
        on = st.pos[e][st.pos[e] >= 0]
        assert len(set(on.tolist())) == len(on)  # one cube per cell
        assert (st.held[e] >= 0) == (e % 2 == 0) == ((st.pos[e] < 0).sum() == 1)
    misplaced = (st.pos != tasks.goal).sum(1)
    assert (misplaced[:250] == 1).any()  # some near-goal states are one cube away


def test_table_marks_sizes_a_fixed_input_planner_cannot_take() -> None:
    entries = [
        R.Entry("expert", lambda c: R.ExpertPolicy()),
        R.Entry("greedy", lambda c: R.GreedyPolicy(), max_episodes=10),
        R.Entry("fixed-n4", lambda c: R.ExpertPolicy() if c.n_cubes == 4 else None),
    ]
    conds = R.table_conditions(((2, 10), (4, 10)), (0.2,), (0.0,), episodes=20, swap_episodes=30)
    rows = R.build_table(entries, conds)
    assert len(rows) == 9
    fixed = {r["condition"]: r for r in rows if r["planner"] == "fixed-n4"}
    assert (
        fixed["N=2 G=10 p=0.2 q=0.0"]["skipped"] and fixed["N=4 G=10 p=0.2 q=0.0"]["episodes"] == 20
    )
    assert all(r["episodes"] == 10 for r in rows if r["planner"] == "greedy")
    md = R.table_markdown(rows)
    assert md.count("\n") == 11 and "| — |" in md and "swap p=0.6" in md


def test_latency_sweep_records_median_and_range_over_runs() -> None:
    lat = R.latency_sweep("expert", ExpertPolicy, sizes=(2, 4), decisions=10, runs=5)
    assert [r["n_cubes"] for r in lat] == [2, 4]
    assert all(r["runs"] == 5 and r["min_s"] <= r["median_s"] <= r["max_s"] for r in lat)
    stop = R.latency_sweep("x", ExpertPolicy, sizes=(2, 4), decisions=5, stop_above_s=0.0)
    assert len(stop) == 1


def test_rollout_record_and_sweep_for_the_expert(tmp_path) -> None:
    rec = R.rollout("expert", R.grid_condition(8, 10, 0.45, 0.05, episodes=20))
    assert rec["success"] == 100.0 and rec["steps_over_expert"] == 1.0 and rec["budget"] == 260
    out = R.sweep_cubes(
        "expert", tmp_path / "s.png", ((2, 10), (4, 10)), episodes=20, latency_sizes=(2, 8)
    )
    assert (tmp_path / "s.png").exists() and len(out["rows"]) == 2
    assert [r["n_cubes"] for r in out["latency"]] == [2, 8]


def test_batched_applicability_is_the_domains() -> None:
    """The harness's one batched applicability (evaluation.rearrange.expert.applicable) says
    what Domain.preconditions says, on random legal states and random actions, cells and cube
    indices off the grid and out of range included."""
    rng = np.random.default_rng(11)
    cases = _random_cases(300, 12)
    for g, _task, state in cases:
        n = len(state.positions)
        st = R.StateBatch(
            np.array([[-1 if p is None else R.pos_cell(p, g) for p in state.positions]]),
            np.array([-1 if state.held is None else state.held]),
        )
        occ = R.occupancy(st.pos, g * g)
        kinds = rng.integers(0, 3, 8)
        acts = R.ActionBatch(kinds, rng.integers(-2, n + 2, 8), rng.integers(-3, g * g + 3, 8))
        got = R.applicable(np.repeat(st.held, 8), np.repeat(occ, 8, 0), acts, n)
        for i in range(8):
            a = acts.action(i, g)
            assert got[i] == Domain(g).applicable(state, a), (state, a)
