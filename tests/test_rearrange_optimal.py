"""The expert is optimal: its cost formula and its choices checked against optimal classical
planners (pyperplan A* with LM-cut on 200+ tasks, Fast Downward's optimal search on a few).

States are drawn the ways a closed loop reaches them: task starts, uniformly random legal
states (a cube held, cubes on the buffer and on other cubes' goals), and states midway through
episodes with failures and disturbances; on small dense grids (3x3 .. 5x5) where crowding bites.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from neuroplanner.baselines.rearrange_pddl import parse_action, problem_pddl, solve
from neuroplanner.world import rearrange as R
from neuroplanner.world.domain import DONE, Domain, State, Task, place
from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv, run_episode

N_TASKS = 200


def _cases(n: int, seed: int) -> list[tuple[Domain, Task, State, str]]:
    """``n`` (domain, task, state, how the state was reached), N <= 6 on 3x3 .. 5x5 grids."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        grid = int(rng.choice([3, 3, 4, 4, 5]))
        cubes = int(rng.integers(1, 7))
        d = Domain(grid)
        task = R.random_task(d, cubes, rng)
        kind = ("start", "random", "episode")[k % 3]
        if kind == "start":
            state = task.initial_state
        elif kind == "random":
            state = R.random_state(d, cubes, rng)
        else:  # midway through an episode with failures and disturbances
            env = RearrangeEnv(cubes, grid, p=0.45, q=0.2)
            ep = run_episode(ExpertPolicy(d), env, seed=int(rng.integers(2**31)), task=task)
            state = ep.states[int(rng.integers(len(ep.states)))]
        out.append((d, task, state, kind))
    return out


def _check_plan(d: Domain, task: Task, state: State, plan: list) -> None:
    """The optimal plan is executable, reaches the goal, and the formula holds along it (every
    suffix of an optimal plan is optimal, so state ``i`` on it is ``len - i`` from the goal)."""
    s = state
    for i, a in enumerate(plan):
        assert R.optimal_cost(d, task, s) == len(plan) - i, (task, s, plan)
        assert R.is_optimal(d, task, s, a), (task, s, a)  # metrics accept the planner's choice
        s = d.apply(s, a)
    assert R.solved(d, task, s) and R.optimal_cost(d, task, s) == 0


def test_expert_is_optimal_against_pyperplan_astar_lmcut(tmp_path: Path) -> None:
    kinds = {"held": 0, "buffer_occupied": 0, "after_failures": 0}
    cases = _cases(N_TASKS, seed=2026)
    for d, task, state, how in cases:
        kinds["held"] += state.held is not None
        kinds["buffer_occupied"] += not d.is_free(state, task.temp)
        kinds["after_failures"] += how == "episode"
        plan = solve("pyperplan", d, task, state, tmp_path)
        assert R.optimal_cost(d, task, state) == len(plan)
        _check_plan(d, task, state, plan)
        a = R.expert_action(d, task, state)
        if a == DONE:
            assert plan == []
            continue
        if plan and a == plan[0]:
            continue  # the expert's first action is the planner's: it starts an optimal plan
        rest = solve("pyperplan", d, task, d.apply(state, a), tmp_path)
        assert len(rest) == len(plan) - 1, (task, state, a)  # ... and so does any other choice
    assert len(cases) >= 200
    assert min(kinds.values()) >= 20, kinds  # the hard states are all well represented


def test_expert_is_optimal_against_fast_downward(tmp_path: Path) -> None:
    pytest.importorskip("up_fast_downward")
    for d, task, state, _ in _cases(8, seed=7):
        plan = solve("fd", d, task, state, tmp_path)
        assert R.optimal_cost(d, task, state) == len(plan)
        _check_plan(d, task, state, plan)


def test_problem_pddl_from_a_state_with_a_held_cube() -> None:
    d = Domain(3)
    task = Task(start=((0.0, 0.0), (1.0, 0.0)), goal=((1.0, 0.0), (0.0, 0.0)), temp=(2.0, 2.0))
    text = problem_pddl(d, task, State((None, (1.0, 0.0)), held=0))
    assert "(holding A)" in text and "(at B c1_0)" in text and "(clear c0_0)" in text
    assert "(at A c1_0) (at B c0_0) (handempty)" in text
    assert parse_action("(place A c2_1)", 2) == place(2.0, 1.0)
