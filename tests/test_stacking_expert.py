"""The stacking expert and its bounds against an exact search on tiny tasks."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from neuroplanner.world.stacking.expert import (
    StackExpert,
    base_bound,
    expert_action,
    expert_plan,
    lower_bound,
    misplaced,
    us_plan,
)
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.hitting import strong_lower_bound, table_set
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


def optimal_cost(task: StackTask, start: StackState) -> int:
    """Breadth-first search over the whole state space (tiny tasks only)."""
    if is_goal(task, start):
        return 0
    seen = {start: 0}
    frontier = deque([start])
    while frontier:
        u = frontier.popleft()
        for a in applicable_actions(u):
            v = apply(u, a)
            if v not in seen:
                seen[v] = seen[u] + 1
                if is_goal(task, v):
                    return seen[v]
                frontier.append(v)
    raise AssertionError("goal unreachable")


def run(task: StackTask, plan: list) -> StackState:
    s = task.init
    for a in plan:
        s = apply(s, a)
    return s


def test_bounds_sandwich_the_optimum_on_tiny_tasks() -> None:
    rng = np.random.default_rng(11)
    ratios = []
    for k in range(60):
        task = random_task(int(rng.integers(2, 6)), rng, partial=0.3 if k % 3 == 0 else 0.0)
        opt = optimal_cost(task, task.init)
        plan = expert_plan(task, task.init)
        assert is_goal(task, run(task, plan))
        lb, strong = lower_bound(task, task.init), strong_lower_bound(task, task.init)
        assert lb <= strong <= opt <= len(plan), (task, lb, strong, opt, len(plan))
        assert len(us_plan(task, task.init)) >= opt
        ratios.append(len(plan) / max(opt, 1))
    assert np.mean(ratios) < 1.02


def test_inverted_tower_needs_every_block_moved_once() -> None:
    n = 6
    init = StackState.from_towers(n, [list(range(n))])
    inverted = StackTask(block_names(n), init, tuple(list(range(1, n)) + [TABLE]))
    plan = expert_plan(inverted, init)
    assert is_goal(inverted, run(inverted, plan))
    assert len(plan) == lower_bound(inverted, init) == 2 * n


def test_self_deadlock_counts_a_second_move() -> None:
    # b1 on b2 on b3; goal b1 on b3: b1 must move off, b2 away, b1 back: 2 moves of b1
    init = StackState.from_towers(3, [[2, 1, 0]])
    task = StackTask(block_names(3), init, (2, TABLE, TABLE))
    assert lower_bound(task, init) == optimal_cost(task, init) == len(expert_plan(task, init))


def test_expert_from_any_state_reaches_the_goal_and_held_block_is_placed() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        task = random_task(7, rng)
        s = random_state(7, rng, held=True)
        ex = StackExpert(task, s)
        for _ in range(4 * 7 + 2):
            a = ex.action(s)
            if a.op is Op.DONE:
                break
            s = apply(s, a)
        assert is_goal(task, s)
        assert len(misplaced(task, s)) == 0


def test_expert_action_replans_after_an_unexpected_state() -> None:
    rng = np.random.default_rng(4)
    task = random_task(8, rng)
    s = task.init
    for step in range(80):
        a = expert_action(task, s)
        if a.op is Op.DONE:
            break
        if step % 3 == 1 and a.op in (Op.STACK, Op.PUTDOWN):
            s = apply(s, type(a)(Op.PUTDOWN, a.block))  # the block falls onto the table
        else:
            s = apply(s, a)
    assert is_goal(task, s)


def test_table_set_hits_every_deadlock() -> None:
    rng = np.random.default_rng(9)
    for _ in range(10):
        task = random_task(12, rng, p_new=0.15)
        ts = table_set(task, task.init)
        assert ts.bound <= len(ts.blocks)
        plan = expert_plan(task, task.init)
        assert len(plan) <= base_bound(task, task.init) + 2 * len(ts.blocks)


@pytest.mark.parametrize("n", [1, 2])
def test_tiny_worlds(n: int) -> None:
    task = StackTask(block_names(n), StackState((TABLE,) * n), (TABLE,) * n)
    assert expert_action(task, task.init).op is Op.DONE
    assert lower_bound(task, task.init) == 0
