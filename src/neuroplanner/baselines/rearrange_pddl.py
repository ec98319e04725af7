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

import logging
import tempfile
from collections.abc import Callable
from pathlib import Path

from neuroplanner.baselines.pddl import DOMAIN_PDDL, cell_name
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Action, Domain, State, Task, cube_name, pick, place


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


def parse_action(text: str, n_cubes: int) -> Action:
    """``pick b c1_2`` / ``(place B c3_4)`` / ``pick(b, c1_2)`` -> the world's action."""
    words = text.replace("(", " ").replace(")", " ").replace(",", " ").split()
    verb, cube, cell = (w.lower() for w in words[:3])
    names = {cube_name(i).lower(): i for i in range(n_cubes)}
    if verb == "pick":
        return pick(names[cube])
    x, y = cell[1:].split("_")
    return place(float(x), float(y))


# --- planners ------------------------------------------------------------------------------
def _write(workdir: Path, domain: Domain, task: Task, state: State) -> tuple[Path, Path]:
    dom_file, prob_file = workdir / "domain.pddl", workdir / "problem.pddl"
    if not dom_file.exists():
        dom_file.write_text(DOMAIN_PDDL)
    prob_file.write_text(problem_pddl(domain, task, state))
    return dom_file, prob_file


def pyperplan_plan(
    domain: Domain, task: Task, state: State, workdir: Path, optimal: bool = True
) -> list[Action]:
    """A plan by pyperplan: A* with LM-cut (optimal) or greedy best-first with h_FF."""
    try:
        from pyperplan import grounding
        from pyperplan.heuristics.lm_cut import LmCutHeuristic
        from pyperplan.heuristics.relaxation import hFFHeuristic
        from pyperplan.pddl.parser import Parser
        from pyperplan.search import astar_search, greedy_best_first_search
    except ImportError:
        raise NeuroplannerError(
            "the pyperplan baseline needs pyperplan: pip install 'neuroplanner[baselines]'"
        ) from None
    logging.getLogger().setLevel(logging.WARNING)
    dom_file, prob_file = _write(workdir, domain, task, state)
    parser = Parser(str(dom_file), str(prob_file))
    grounded = grounding.ground(parser.parse_problem(parser.parse_domain()))
    if optimal:
        solution = astar_search(grounded, LmCutHeuristic(grounded))
    else:
        solution = greedy_best_first_search(grounded, hFFHeuristic(grounded))
    if solution is None:
        raise NeuroplannerError("pyperplan found no plan")
    return [parse_action(op.name, task.n_cubes) for op in solution]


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
    dom_file, prob_file = _write(workdir, domain, task, state)
    problem = PDDLReader().parse_problem(str(dom_file), str(prob_file))
    name = "fast-downward-opt" if optimal else "fast-downward"
    with ups.OneshotPlanner(name=name) as planner:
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
