"""The rearrangement task in PDDL from any discrete state, and optimal classical planners on it.

The domain is the swap's STRIPS domain (``pick``/``place`` with ``clear`` cells): nothing in it
is specific to two cubes. A problem lists the cubes, the cells, the state's facts (a held cube
is ``holding``; the buffer is just a cell) and the goal: every cube at its goal cell, hand
empty. Two optimal planners solve it, each grounding the problem afresh:

- ``fd``: Fast Downward's optimal configuration through ``unified-planning``
  (``OneshotPlanner(name="fast-downward-opt")``, A* with an admissible heuristic);
- ``pyperplan``: pyperplan's A* with the admissible LM-cut heuristic, in process.

Every pick and place costs 1, so the optimal plan length is the optimal number of primitives.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.baselines.pddl import cell_name, parse_action, pyperplan_solve, write_problem
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, State, Task, cube_name


def problem_pddl(domain: Domain, task: Task, state: State, name: str = "rearrange") -> str:
    """A PDDL problem: ``state`` as the initial facts, every cube at its goal, hand empty."""
    if domain.continuous:
        raise NeuroplannerError("PDDL export needs the discrete domain (continuous=False)")
    n = task.n_cubes
    cubes = " ".join(cube_name(i) for i in range(n))
    cells = " ".join(f"c{x}_{y}" for x in range(domain.grid) for y in range(domain.grid))
    init = " ".join(sorted(f"({f})" for f in domain.facts(state)))
    goals = [f"(at {cube_name(i)} {cell_name(g)})" for i, g in enumerate(task.goal)]
    return (
        f"(define (problem {name}) (:domain cubeswap)\n"
        f"  (:objects {cubes} - cube {cells} - cell)\n"
        f"  (:init {init})\n"
        f"  (:goal (and {' '.join(goals)} (handempty))))\n"
    )


# --- planners ------------------------------------------------------------------------------
def pyperplan_plan(
    domain: Domain, task: Task, state: State, workdir: Path, optimal: bool = True
) -> list[Action]:
    """A plan by pyperplan: A* with LM-cut (optimal) or greedy best-first with h_FF."""
    names = pyperplan_solve(workdir, problem_pddl(domain, task, state), optimal)
    return [parse_action(name, task.n_cubes) for name in names]


def fd_plan(
    domain: Domain, task: Task, state: State, workdir: Path, optimal: bool = True
) -> list[Action]:
    """A plan by Fast Downward through unified-planning: optimal search (``fast-downward-opt``)
    or its default satisficing configuration."""
    try:
        import unified_planning.shortcuts as ups
        from unified_planning.io import PDDLReader
    except ImportError:
        raise NeuroplannerError(
            "the Fast Downward baseline needs unified-planning and up-fast-downward: "
            "pip install unified-planning up-fast-downward"
        ) from None
    ups.get_environment().credits_stream = None
    dom_file, prob_file = write_problem(workdir, problem_pddl(domain, task, state))
    problem = PDDLReader().parse_problem(str(dom_file), str(prob_file))
    name = "fast-downward-opt" if optimal else "fast-downward"
    # Fast Downward's translator writes output.sas into the working directory: run it in ours,
    # or two planners started from one directory overwrite each other's task
    with contextlib.chdir(workdir), ups.OneshotPlanner(name=name) as planner:
        result = planner.solve(problem)
    if result.plan is None:
        raise NeuroplannerError(f"Fast Downward found no plan ({result.status.name})")
    return [
        parse_action(
            f"{a.action.name} {' '.join(str(p) for p in a.actual_parameters)}", task.n_cubes
        )
        for a in result.plan.actions
    ]


PLANNERS: dict[str, Callable[..., list[Action]]] = {"fd": fd_plan, "pyperplan": pyperplan_plan}


def solve(
    planner: str,
    domain: Domain,
    task: Task,
    state: State,
    workdir: Path | None = None,
    optimal: bool = True,
) -> list[Action]:
    """Ground and solve the problem from ``state`` with planner ``fd`` or ``pyperplan``."""
    if planner not in PLANNERS:
        raise NeuroplannerError(f"unknown planner {planner!r}: use one of {list(PLANNERS)}")
    if workdir is not None:
        return PLANNERS[planner](domain, task, state, workdir, optimal)
    with tempfile.TemporaryDirectory(prefix="neuroplanner-pddl-") as tmp:
        return PLANNERS[planner](domain, task, state, Path(tmp), optimal)


# --- the optimality proof --------------------------------------------------------------------
Case = tuple[Domain, Task, State, str]


def proof_cases(
    n: int, seed: int, max_cubes: int = 6, grids: tuple[int, ...] = (3, 3, 4, 4, 5)
) -> list[Case]:
    """``n`` (domain, task, state, kind) with N <= ``max_cubes`` on small dense grids, the state
    reached three ways in turn: the task's start, a uniformly random legal state (a cube held,
    cubes on the buffer or on other goals), and a state midway through an expert episode with
    failures (p = 0.45) and disturbances (q = 0.2)."""
    from neuroplanner.online.loop import run_episode
    from neuroplanner.world.rearrange import random_state, random_task
    from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv

    rng = np.random.default_rng(seed)
    out: list[Case] = []
    for k in range(n):
        grid = int(rng.choice(grids))
        cubes = int(rng.integers(1, max_cubes + 1))
        d = Domain(grid)
        task = random_task(d, cubes, rng)
        kind = ("start", "random", "episode")[k % 3]
        if kind == "start":
            state = task.initial_state
        elif kind == "random":
            state = random_state(d, cubes, rng)
        else:
            env = RearrangeEnv(cubes, grid, p=0.45, q=0.2)
            ep = run_episode(ExpertPolicy(d), env, seed=int(rng.integers(2**31)), task=task)
            state = ep.states[int(rng.integers(len(ep.states)))]
        out.append((d, task, state, kind))
    return out


def check_optimality(planner: str, cases: list[Case], workdir: Path) -> dict[str, Any]:
    """Hold the expert to an optimal planner on every case; return counts and mismatches.

    Per case: the planner's optimal plan length must equal :func:`optimal_cost`; along that plan
    (every suffix of an optimal plan is optimal) the formula must count down one per step and
    :func:`is_optimal` must accept each planner action; and the expert's action must start an
    optimal plan (it is the planner's first action, or a second planner call from the state
    after it is one step shorter).
    """
    from neuroplanner.world.rearrange import expert_action, is_optimal, optimal_cost, solved

    out: dict[str, Any] = {
        "planner": planner,
        "tasks": len(cases),
        "states_on_plans": 0,
        "second_calls": 0,
        "held": 0,
        "buffer_occupied": 0,
        "after_failures": 0,
        "mismatches": [],
    }
    bad = out["mismatches"]
    for d, task, state, kind in cases:
        out["held"] += state.held is not None
        out["buffer_occupied"] += not d.is_free(state, task.temp)
        out["after_failures"] += kind == "episode"
        plan = solve(planner, d, task, state, workdir)
        s = state
        for i, a in enumerate(plan + [None]):
            out["states_on_plans"] += 1
            if optimal_cost(d, task, s) != len(plan) - i:
                bad.append(
                    {"what": "cost", "task": repr(task), "state": repr(s), "plan": len(plan)}
                )
            if a is None:
                break
            if not is_optimal(d, task, s, a):
                bad.append({"what": "is_optimal", "state": repr(s), "action": str(a)})
            s = d.apply(s, a)
        if not solved(d, task, s):
            bad.append({"what": "plan does not solve", "task": repr(task)})
        a = expert_action(d, task, state)
        if (a == DONE) != (plan == []):
            bad.append({"what": "done", "task": repr(task), "state": repr(state)})
        if a == DONE or (plan and a == plan[0]):
            continue
        out["second_calls"] += 1
        rest = solve(planner, d, task, d.apply(state, a), workdir)
        if len(rest) != len(plan) - 1:
            bad.append({"what": "expert", "task": repr(task), "state": repr(state), "a": str(a)})
    return out
