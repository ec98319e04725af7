"""The two-arm yardstick: CP-SAT's optimal makespan equals a breadth-first search over joint
actions on tiny tasks, its plans run, and the lower bound and the expert bracket it."""

from __future__ import annotations

import numpy as np
import pytest

from neuroplanner.world.domain import Task
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.twoarms import (
    TwoArmDomain,
    TwoArmState,
    initial_state,
    makespan_lower_bound,
    random_state,
)

pytest.importorskip("ortools")
from neuroplanner.baselines.twoarms_cpsat import (
    bfs_makespan,
    check_plan,
    expert_makespan,
    model_cells,
    optimal_makespan,
)


def _cases() -> list[tuple[TwoArmDomain, Task, TwoArmState]]:
    rng = np.random.default_rng(20)
    out = []
    for grid, split, n in [(3, 0.6, 1), (3, 0.6, 2), (3, 0.6, 3), (4, 0.6, 2), (4, 0.75, 2)]:
        dom = TwoArmDomain(grid, split)
        for _ in range(4):
            task = random_task(dom.table, n, rng)
            out.append((dom, task, initial_state(task)))
            out.append((dom, task, random_state(dom, n, rng)))
    return out


def test_cpsat_equals_breadth_first_search_and_its_plans_run() -> None:
    for dom, task, state in _cases():
        best = bfs_makespan(dom, task, state)
        opt = optimal_makespan(dom, task, state)
        assert opt.optimal and opt.makespan == best, (task, state)
        assert check_plan(dom, task, state, opt.plan) and len(opt.plan) == best
        assert makespan_lower_bound(dom, task, state) <= best <= expert_makespan(dom, task, state)


def test_a_wrong_plan_is_refused() -> None:
    dom = TwoArmDomain(3)
    task = Task(start=((0.0, 0.0),), goal=((2.0, 2.0),), temp=(0.0, 2.0))
    opt = optimal_makespan(dom, task, initial_state(task))
    assert opt.makespan == 4  # through the band: pick, place, pick, place
    assert not check_plan(dom, task, initial_state(task), opt.plan[:-1])
    assert not check_plan(dom, task, initial_state(task), (opt.plan[1], *opt.plan[1:]))


def test_model_cells_keep_goals_and_occupied_cells_and_n_spares_per_reach_class() -> None:
    dom = TwoArmDomain(10, 0.6)
    task = random_task(dom.table, 3, np.random.default_rng(0))
    cells = model_cells(dom, task, initial_state(task))
    assert {(g[0], g[1]) for g in (*task.goal, *task.start)} <= set(cells)
    spare = [c for c in cells if c not in {*task.goal, *task.start}]
    assert len(spare) == 3 * 3  # three classes: left only, band, right only


def test_the_experts_plan_through_the_harness_is_the_successor_loops() -> None:
    """The expert's failure-free plan and makespan (the search's cap, its fallback plan) are
    those of the plain loop over ``TwoArmDomain.successor`` they were computed by before, from
    start and random states, solved ones included; and a short limit caps the makespan."""
    from neuroplanner.baselines.twoarms_cpsat import _expert_plan
    from neuroplanner.world.twoarms.expert import expert_joint
    from neuroplanner.world.twoarms.rules import solved

    rng = np.random.default_rng(4)
    for grid, split, n in [(4, 0.6, 1), (6, 0.6, 3), (10, 0.5, 6), (10, 0.7, 5)]:
        dom = TwoArmDomain(grid, split)
        for k in range(6):
            task = random_task(dom.table, n, rng)
            state = initial_state(task) if k % 2 else random_state(dom, n, rng)
            want, s = [], state
            while not solved(task, s):
                want.append(expert_joint(dom, task, s))
                s = dom.successor(s, want[-1])
            assert _expert_plan(dom, task, state) == tuple(want)
            assert expert_makespan(dom, task, state) == len(want)
            assert expert_makespan(dom, task, state, limit=1) == min(len(want), 2)
