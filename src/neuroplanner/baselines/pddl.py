"""The swap domain as PDDL (STRIPS with types), and a problem from any discrete state."""

from __future__ import annotations

import logging
from pathlib import Path

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import CUBE_NAMES, Action, Domain, Pos, State, cube_name, pick, place

DOMAIN_PDDL = """(define (domain cubeswap)
  (:requirements :strips :typing)
  (:types cube cell)
  (:predicates (at ?c - cube ?p - cell) (holding ?c - cube) (handempty) (clear ?p - cell))
  (:action pick
    :parameters (?c - cube ?p - cell)
    :precondition (and (handempty) (at ?c ?p))
    :effect (and (holding ?c) (clear ?p) (not (at ?c ?p)) (not (handempty))))
  (:action place
    :parameters (?c - cube ?p - cell)
    :precondition (and (holding ?c) (clear ?p))
    :effect (and (at ?c ?p) (handempty) (not (holding ?c)) (not (clear ?p)))))
"""


def cell_name(p: Pos) -> str:
    return f"c{int(p[0])}_{int(p[1])}"


def parse_action(text: str, n_cubes: int) -> Action:
    """``pick b c1_2`` / ``(place B c3_4)`` / ``pick(b, c1_2)`` -> the world's action."""
    words = text.replace("(", " ").replace(")", " ").replace(",", " ").split()
    verb, cube, cell = (w.lower() for w in words[:3])
    names = {cube_name(i).lower(): i for i in range(n_cubes)}
    if verb == "pick":
        return pick(names[cube])
    x, y = cell[1:].split("_")
    return place(float(x), float(y))


def problem_pddl(domain: Domain, state: State, goal: tuple[Pos, ...], name: str = "swap") -> str:
    """A problem: the objects, ``state`` as the initial facts, cube ``i`` at ``goal[i]``."""
    if domain.continuous:
        raise ValueError("PDDL export needs the discrete domain")
    n = len(state.positions)
    cubes = " ".join(CUBE_NAMES[:n])
    cells = " ".join(f"c{x}_{y}" for x in range(domain.grid) for y in range(domain.grid))
    init = sorted(f"({f})" for f in domain.facts(state))
    goals = [f"(at {CUBE_NAMES[i]} {cell_name(g)})" for i, g in enumerate(goal)] + ["(handempty)"]
    return (
        f"(define (problem {name}) (:domain cubeswap)\n"
        f"  (:objects {cubes} - cube {cells} - cell)\n"
        f"  (:init {' '.join(init)})\n"
        f"  (:goal (and {' '.join(goals)})))\n"
    )


def write_problem(workdir: Path, problem: str) -> tuple[Path, Path]:
    """``domain.pddl`` (written once per directory: the domain never changes) and
    ``problem.pddl`` in ``workdir``, for the planners that read files; their paths."""
    dom_file, prob_file = workdir / "domain.pddl", workdir / "problem.pddl"
    if not dom_file.exists():
        dom_file.write_text(DOMAIN_PDDL)
    prob_file.write_text(problem)
    return dom_file, prob_file


def pyperplan_solve(workdir: Path, problem: str, optimal: bool) -> list[str]:
    """The operator names of pyperplan's plan for ``problem``, parsed and grounded afresh: A*
    with LM-cut when ``optimal``, else greedy best-first with h_FF (the swap replanner's).
    pyperplan is an optional dependency: without it, an error that says how to install it."""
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
    logging.getLogger().setLevel(logging.WARNING)  # pyperplan logs every search at INFO
    dom_file, prob_file = write_problem(workdir, problem)
    parser = Parser(str(dom_file), str(prob_file))
    task = grounding.ground(parser.parse_problem(parser.parse_domain()))
    if optimal:
        solution = astar_search(task, LmCutHeuristic(task))
    else:
        solution = greedy_best_first_search(task, hFFHeuristic(task))
    if solution is None:
        raise NeuroplannerError("pyperplan found no plan")
    return [op.name for op in solution]
