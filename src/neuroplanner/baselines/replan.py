"""A classical replanner: at every step, plan from the current observation with pyperplan.

The goal is read off the first observation (A to B's cell, B to A's), as the network must; the
first action of each fresh plan is executed, so failures are handled by planning again.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Any

from neuroplanner.baselines.pddl import DOMAIN_PDDL, problem_pddl
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import CUBE_NAMES, DONE, Action, Domain, Pos, State, pick, place


def _pyperplan() -> tuple[Any, Any, Any, Any]:  # the pyperplan modules we use
    try:
        from pyperplan import grounding
        from pyperplan.heuristics.relaxation import hFFHeuristic
        from pyperplan.pddl.parser import Parser
        from pyperplan.search import greedy_best_first_search
    except ImportError:
        raise NeuroplannerError(
            "the pyperplan baseline needs pyperplan: pip install 'neuroplanner[baselines]'"
        ) from None
    logging.getLogger().setLevel(logging.WARNING)
    return Parser, grounding, greedy_best_first_search, hFFHeuristic


def plan(domain: Domain, state: State, goal: tuple[Pos, ...], workdir: Path) -> list[Action]:
    """A whole plan from ``state`` to ``goal`` (GBFS with h_FF), parsed and grounded afresh."""
    parser_cls, grounding, gbfs, hff = _pyperplan()
    dom_file, prob_file = workdir / "domain.pddl", workdir / "problem.pddl"
    if not dom_file.exists():
        dom_file.write_text(DOMAIN_PDDL)
    prob_file.write_text(problem_pddl(domain, state, goal))
    parser = parser_cls(str(dom_file), str(prob_file))
    task = grounding.ground(parser.parse_problem(parser.parse_domain()))
    solution = gbfs(task, hff(task))
    if solution is None:
        raise NeuroplannerError("pyperplan found no plan")
    return [_action(op.name) for op in solution]


def _action(name: str) -> Action:
    verb, cube, cell = name.strip("()").split()
    if verb == "pick":
        return pick(CUBE_NAMES.index(cube.upper()))
    x, y = cell[1:].split("_")
    return place(float(x), float(y))


class ReplanPolicy:
    """One pyperplan call per decision; ``Done`` once the goal holds."""

    name = "pyperplan-replan"

    def __init__(self, domain: Domain) -> None:
        self.domain = domain
        self._dir = tempfile.TemporaryDirectory(prefix="neuroplanner-pddl-")
        self.goals: dict[int, tuple[Pos, ...]] = {}

    def reset(self) -> None:
        self.goals = {}

    def decide(self, row: int, state: State, temp: Pos | None) -> Action:
        if row not in self.goals:  # the first observation: A0 and B0 fix the goal
            a0, b0 = state.positions[0], state.positions[1]
            self.goals[row] = (b0, a0)  # type: ignore[assignment]
        goal = self.goals[row]
        if state.hand_empty and all(p == g for p, g in zip(state.positions, goal, strict=True)):
            return DONE
        return plan(self.domain, state, goal, Path(self._dir.name))[0]
