"""Property tests of the rearrangement world: failures, disturbances, tasks, the expert."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.loop import run_episode
from neuroplanner.world import rearrange as R
from neuroplanner.world.domain import (
    DONE,
    Domain,
    Primitive,
    State,
    Task,
    pick,
    place,
)
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv

seeds = st.integers(0, 2**32 - 1)


def _world(seed: int, grid: int, n: int) -> tuple[Domain, Task, State, np.random.Generator]:
    rng = np.random.default_rng(seed)
    d = Domain(grid)
    n = min(n, grid * grid - 1)
    return d, R.random_task(d, n, rng), R.random_state(d, n, rng), rng


# --- failure semantics ---------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(3, 6), st.integers(1, 8))
def test_failed_pick_changes_nothing(seed: int, grid: int, n: int) -> None:
    d, _, s, rng = _world(seed, grid, n)
    s = State(s.positions if s.held is None else _drop_held(d, s, rng).positions, None)
    cube = int(rng.integers(len(s.positions)))
    assert d.apply_failed(s, pick(cube), rng) == s


def _drop_held(d: Domain, s: State, rng: np.random.Generator) -> State:
    assert s.held is not None
    pos = list(s.positions)
    pos[s.held] = d.random_free(rng, s, avoid=[])
    return State(tuple(pos), None)


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(3, 6), st.integers(1, 8))
def test_failed_place_drops_on_a_free_cell_other_than_the_target(
    seed: int, grid: int, n: int
) -> None:
    d, _, s, rng = _world(seed, grid, n)
    if s.held is None:
        s = d.apply(s, pick(0))
    free = [(float(x), float(y)) for x in range(grid) for y in range(grid) if d.is_free(s, (x, y))]
    target = free[int(rng.integers(len(free)))]
    out = d.apply_failed(s, place(*target), rng)
    assert out.held is None
    assert out.positions[s.held] in free and out.positions[s.held] != target
    others = [i for i in range(len(s.positions)) if i != s.held]
    assert all(out.positions[i] == s.positions[i] for i in others)


def test_failed_place_is_uniform_over_free_cells_goals_and_buffer_included() -> None:
    d = Domain(3)
    task = Task(start=((0.0, 0.0), (1.0, 1.0)), goal=((2.0, 2.0), (0.0, 2.0)), temp=(2.0, 0.0))
    s = d.apply(task.initial_state, pick(0))
    rng = np.random.default_rng(0)
    target = (1.0, 0.0)
    counts = Counter(d.apply_failed(s, place(*target), rng).positions[0] for _ in range(7000))
    # 9 cells - cube B - the target = 7 cells, among them both goals, the buffer, A's own cell
    assert set(counts) == {(x, y) for x in (0.0, 1.0, 2.0) for y in (0.0, 1.0, 2.0)} - {
        (1.0, 1.0),
        target,
    }
    assert {(2.0, 2.0), (0.0, 2.0), (2.0, 0.0)} <= set(counts)
    assert all(800 < c < 1200 for c in counts.values())  # 1000 each; 6 sigma is ~170


# --- disturbances -------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(3, 6), st.integers(1, 8))
def test_disturbance_moves_one_table_cube_to_a_free_cell(seed: int, grid: int, n: int) -> None:
    d, _, s, rng = _world(seed, grid, n)
    out = s
    for _ in range(20):  # q < 1, so a draw may pass without a move; 20 misses have p ~ 1e-60
        out = R.Disturbance(0.999).apply(d, s, rng)
        if out != s:
            break
    moved = [i for i, (a, b) in enumerate(zip(s.positions, out.positions, strict=True)) if a != b]
    on_table = [p for p in s.positions if p is not None]
    if len(on_table) == 0:
        assert out == s
        return
    assert len(moved) == 1 and out.held == s.held
    i = moved[0]
    assert s.positions[i] is not None and out.positions[i] is not None
    assert d.is_free(s, out.positions[i])  # it landed on a cell that was free


def test_no_disturbance_at_q_zero_and_q_out_of_range_is_a_user_error() -> None:
    d, _, s, rng = _world(1, 4, 5)
    assert all(R.Disturbance(0.0).apply(d, s, rng) == s for _ in range(100))
    with pytest.raises(NeuroplannerError):
        R.Disturbance(1.0)


def test_disturbance_rate_matches_q() -> None:
    d, _, s, rng = _world(2, 10, 6)
    hits = sum(R.Disturbance(0.05).apply(d, s, rng) != s for _ in range(20_000))
    assert 800 < hits < 1200  # 1000 expected, sigma ~31


# --- tasks --------------------------------------------------------------------------------
@settings(max_examples=80, deadline=None)
@given(seeds, st.integers(3, 12), st.integers(1, 20), st.booleans())
def test_random_tasks_are_legal(seed: int, grid: int, n: int, continuous: bool) -> None:
    d = Domain(grid, continuous)
    n = min(n, grid * grid - 1, grid * grid // 5 if continuous else 999)
    task = R.random_task(d, n, np.random.default_rng(seed))
    R.check_task(d, task)
    assert task.n_cubes == n
    assert all(d.is_free(State(task.start), task.temp) for _ in [0])
    assert d.is_free(State(task.goal), task.temp)


def test_illegal_tasks_are_user_errors() -> None:
    d = Domain(4)
    good = Task(start=((0.0, 0.0), (1.0, 0.0)), goal=((1.0, 0.0), (0.0, 0.0)), temp=(3.0, 3.0))
    R.check_task(d, good)
    bad = [
        Task(start=((0.0, 0.0), (0.0, 0.0)), goal=good.goal, temp=good.temp),  # shared start
        Task(start=good.start, goal=((2.0, 2.0), (2.0, 2.0)), temp=good.temp),  # shared goal
        Task(start=good.start, goal=good.goal, temp=(0.0, 0.0)),  # buffer not free
        Task(start=good.start, goal=((9.0, 0.0), (0.0, 0.0)), temp=good.temp),  # off the table
        Task(start=good.start, goal=good.goal[:1], temp=good.temp),  # a goal missing
    ]
    for t in bad:
        with pytest.raises(NeuroplannerError):
            R.check_task(d, t)
    with pytest.raises(NeuroplannerError):
        R.random_task(Domain(3), 9, np.random.default_rng(0))  # no room left for the buffer


def test_random_tasks_have_chains_and_cycles_of_many_lengths() -> None:
    d, rng = Domain(4), np.random.default_rng(0)
    lengths: Counter[int] = Counter()
    for _ in range(400):
        task = R.random_task(d, 10, rng)
        s = R.structure(d, task, task.initial_state)
        lengths.update(len(c) for c in s.cycles)
        assert set(s.heads) <= set(s.misplaced)
    assert {2, 3, 4, 5} <= set(lengths)


def test_swap_is_one_cycle_of_two() -> None:
    d = Domain(10)
    task = Task(start=((1.0, 2.0), (5.0, 6.0)), goal=((5.0, 6.0), (1.0, 2.0)), temp=(9.0, 0.0))
    s = R.structure(d, task, task.initial_state)
    assert s.cycles == ((0, 1),) and s.heads == ()
    assert R.optimal_cost(d, task, task.initial_state) == 6  # the thesis's six primitives


# --- the expert ---------------------------------------------------------------------------
@settings(max_examples=80, deadline=None)
@given(seeds, st.integers(3, 8), st.integers(1, 12))
def test_failure_free_expert_uses_exactly_misplaced_plus_cycles_moves(
    seed: int, grid: int, n: int
) -> None:
    d, task, _, _ = _world(seed, grid, n)
    s = R.structure(d, task, task.initial_state)
    ep = run_episode(ExpertPolicy(d), RearrangeEnv(task.n_cubes, grid), seed, task=task)
    assert ep.success and ep.actions[-1] == DONE
    assert ep.steps - 1 == 2 * (len(s.misplaced) + len(s.cycles)) == ep.expert_cost


@settings(max_examples=80, deadline=None)
@given(seeds, st.integers(3, 6), st.integers(1, 8))
def test_expert_action_is_applicable_and_among_the_optimal_ones(
    seed: int, grid: int, n: int
) -> None:
    d, task, s, _ = _world(seed, grid, n)
    a = R.expert_action(d, task, s)
    opts = R.optimal_actions(d, task, s)
    assert a in opts and R.is_optimal(d, task, s, a)
    if a.kind is not Primitive.DONE:
        assert d.applicable(s, a)
        after = R.optimal_cost(d, task, d.apply(s, a))
        assert after == R.optimal_cost(d, task, s) - 1
    for b in opts:  # and every listed action keeps the plan optimal too
        if b.kind is not Primitive.DONE:
            assert R.optimal_cost(d, task, d.apply(s, b)) == R.optimal_cost(d, task, s) - 1


def test_done_only_when_solved() -> None:
    d, rng = Domain(5), np.random.default_rng(3)
    for _ in range(300):
        task = R.random_task(d, 6, rng)
        s = R.random_state(d, 6, rng, p_held=0.3)
        assert (R.expert_action(d, task, s) == DONE) == R.solved(d, task, s)
    task = R.random_task(d, 6, rng)
    assert R.expert_action(d, task, State(task.goal)) == DONE


SIZES = [(1, 3), (4, 3), (8, 4), (8, 10), (16, 10), (40, 8)]


@pytest.mark.parametrize(
    ("n", "grid", "continuous"),
    [(n, g, False) for n, g in SIZES] + [(n, g, True) for n, g in SIZES if 4 * n <= g * g],
)  # the continuous table is kept far from jammed: random placements need room
def test_expert_reaches_the_goal_under_failures_and_disturbances(
    n: int, grid: int, continuous: bool
) -> None:
    env = RearrangeEnv(n, grid, p=0.45, q=0.05, continuous=continuous, max_steps=60 * n + 200)
    pol = ExpertPolicy(env.domain)
    for seed in range(12):
        ep = run_episode(pol, env, seed)
        assert ep.success, (n, grid, continuous, seed)
        assert ep.inapplicable == 0


def test_expert_recovers_from_a_disturbance_optimally() -> None:
    # after a disturbance the next decision starts an optimal plan from the state it sees
    env = RearrangeEnv(6, 4, p=0.3, q=0.3)
    pol = ExpertPolicy(env.domain)
    for seed in range(10):
        ep = run_episode(pol, env, seed)
        assert ep.success
        for t, dist in enumerate(ep.disturbed[:-1]):
            if dist is not None:
                s = ep.states[t + 1]
                assert R.is_optimal(env.domain, ep.task, s, ep.actions[t + 1])


# --- the continuous domain ----------------------------------------------------------------
def test_continuous_goal_tolerance_is_a_quarter_cell() -> None:
    d = Domain(10, continuous=True)
    task = Task(start=((0.1, 0.1),), goal=((0.5, 0.5),), temp=(0.9, 0.9))
    w = d.cell_width
    assert R.solved(d, task, State(((0.5 + 0.24 * w, 0.5 - 0.24 * w),)))
    assert not R.solved(d, task, State(((0.5 + 0.26 * w, 0.5),)))
    assert R.TOLERANCE == 0.25


def test_continuous_goal_blocked_by_two_cubes_is_cleared() -> None:
    d = Domain(10, continuous=True)
    w = d.cell_width
    # two cubes each within a cell width of A's goal, on either side of it
    task = Task(
        start=((0.1, 0.1), (0.5 - 0.6 * w, 0.5), (0.5 + 0.6 * w, 0.5)),
        goal=((0.5, 0.5), (0.9, 0.1), (0.1, 0.9)),
        temp=(0.9, 0.9),
    )
    s = R.structure(d, task, task.initial_state)
    assert s.blockers[0] == (1, 2)
    ep = run_episode(ExpertPolicy(d), RearrangeEnv(3, 10, continuous=True), 0, task=task)
    assert ep.success and ep.steps - 1 == 6  # B and C to their free goals, then A


def test_continuous_parking_points_are_free_and_block_no_goal() -> None:
    d, rng = Domain(10, continuous=True), np.random.default_rng(0)
    for _ in range(100):
        task = R.random_task(d, 12, rng)
        s = R.random_state(d, 12, rng, p_held=1.0)
        for a in R.optimal_actions(d, task, s)[:50]:
            assert a.target is not None and d.is_free(s, a.target)
        a = R.expert_action(d, task, s)
        assert d.applicable(s, a)


def test_continuous_goal_blocked_by_a_cube_already_on_its_own_goal() -> None:
    # B sits within tolerance of its goal, yet close enough to A's goal to block it
    d = Domain(10, continuous=True)
    task = Task(start=((0.1, 0.1), (0.524, 0.5)), goal=((0.62, 0.5), (0.5, 0.5)), temp=(0.9, 0.9))
    R.check_task(d, task)
    s = task.initial_state
    assert R.at_goal(d, task, s, 1) and R.structure(d, task, s).blockers == {0: (1,)}
    ep = run_episode(ExpertPolicy(d), RearrangeEnv(2, 10, continuous=True), 0, task=task)
    assert [str(a) for a in ep.actions] == [
        "PickB()",
        "Place(0.500,0.500)",
        "PickA()",
        "Place(0.620,0.500)",
        "Done()",
    ]
    assert ep.success and R.optimal_cost(d, task, s) == 4
