"""A classical replanner: at every step, plan from the current observation with pyperplan.

The goal is read off the first observation (A to B's cell, B to A's), as the network must; the
first action of each fresh plan is executed, so failures are handled by planning again.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from neuroplanner.baselines.pddl import parse_action, problem_pddl, pyperplan_solve
from neuroplanner.world.domain import DONE, Action, Domain, Pos, State


def plan(domain: Domain, state: State, goal: tuple[Pos, ...], workdir: Path) -> list[Action]:
    """A whole plan from ``state`` to ``goal`` (GBFS with h_FF), parsed and grounded afresh."""
    names = pyperplan_solve(workdir, problem_pddl(domain, state, goal), optimal=False)
    return [parse_action(name, len(goal)) for name in names]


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
