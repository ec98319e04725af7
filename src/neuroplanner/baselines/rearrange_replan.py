"""Classical replanners for rearrangement: at every decision, ground and solve from the state.

Each policy takes the task at ``reset(task)`` and the current state at ``act(state)``, writes
the PDDL problem from that state, lets the planner parse, ground and search it, and executes
the first action of the fresh plan. Failures and disturbances are handled by planning again.
By default the searches are satisficing (pyperplan: greedy best-first with h_FF; Fast
Downward: its default configuration through unified-planning); ``optimal=True`` uses the
optimal searches of :mod:`neuroplanner.baselines.rearrange_pddl`.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from neuroplanner.baselines.rearrange_pddl import PLANNERS, solve
from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, State, Task


class RearrangeReplanner:
    """One full planner call per decision (``planner`` is ``"pyperplan"`` or ``"fd"``)."""

    def __init__(self, planner: str, domain: Domain, optimal: bool = False) -> None:
        if planner not in PLANNERS:
            raise NeuroplannerError(f"unknown planner {planner!r}: use one of {list(PLANNERS)}")
        if domain.continuous:
            raise NeuroplannerError("the classical replanners need the discrete domain")
        self.planner, self.domain, self.optimal = planner, domain, optimal
        self.name = f"{'fd' if planner == 'fd' else 'pyperplan'}-replan"
        self._dir = tempfile.TemporaryDirectory(prefix="neuroplanner-replan-")
        self.task: Task | None = None
        self.last_seconds = 0.0  # wall time of the last decision, parsing and grounding included

    def reset(self, task: Task) -> None:
        self.task = task

    def act(self, state: State) -> Action:
        if self.task is None:
            raise NeuroplannerError("call reset(task) before act(state)")
        t0 = time.perf_counter()
        plan = solve(
            self.planner, self.domain, self.task, state, Path(self._dir.name), self.optimal
        )
        self.last_seconds = time.perf_counter() - t0
        return plan[0] if plan else DONE


def pyperplan_replanner(domain: Domain, optimal: bool = False) -> RearrangeReplanner:
    """pyperplan, replanning at every decision."""
    return RearrangeReplanner("pyperplan", domain, optimal)


def fd_replanner(domain: Domain, optimal: bool = False) -> RearrangeReplanner:
    """Fast Downward through unified-planning, replanning at every decision."""
    return RearrangeReplanner("fd", domain, optimal)
