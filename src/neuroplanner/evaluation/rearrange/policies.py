"""The rearrangement harness's batched policies (the ``BatchPolicy`` face of
:mod:`neuroplanner.world.policy`): the vectorised expert, per-episode planners driven row by
row, a yardstick that never parks, and a learned planner."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from neuroplanner.world.domain import (
    Action,
    Domain,
    State,
    Task,
)
from neuroplanner.world.policy import BatchPolicy, Policy
from neuroplanner.world.rearrange_batch import (
    PICK,
    PLACE,
    STOP,
    ActionBatch,
    StateBatch,
    TaskBatch,
    occupancy,
)
from neuroplanner.world.rearrange_batch_expert import batch_structure, expert_batch

# --- policies --------------------------------------------------------------------------------
RearrangePolicy = BatchPolicy[TaskBatch, StateBatch, ActionBatch]
"""What the harness drives (the batched face of :mod:`neuroplanner.world.policy`): the task
specifications at ``reset_batch`` only, then ``act_batch(states, rows)`` with the current states
of episodes ``rows`` (indices into the reset batch). Nothing that the world derives from the
goal is passed after reset."""
StepPolicy = Policy[Task, State, Action]
"""A per-episode planner (the scalar face of the contract): ``reset(task)``, ``act(state)``."""


class ExpertPolicy:
    """The optimal expert, vectorised: world.rearrange.expert_action for every row at once."""

    name = "expert"

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        return expert_batch(self.tasks.take(rows), states)


class RowPolicy:
    """Drives one per-episode planner per row (the scalar expert, a replanner, any planner with
    ``reset(task)`` / ``act(observation)``); ``make()`` builds a fresh one for each episode."""

    def __init__(self, name: str, make: Callable[[Domain], StepPolicy]) -> None:
        self.name, self._make = name, make
        self._rows: list[StepPolicy] = []

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks
        self._rows = []
        for e in range(tasks.episodes):
            pol = self._make(tasks.domain)
            pol.reset(tasks.task(e))
            self._rows.append(pol)

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        g = self.tasks.grid
        acts = [self._rows[int(r)].act(states.state(i, g)) for i, r in enumerate(rows)]
        return ActionBatch.of(acts, g)


class GreedyPolicy:
    """A deliberately weak planner that never parks: it moves a cube whose goal is free and
    says Done when none is (so it gives up on every cycle). A yardstick for the harness."""

    name = "greedy-no-park"

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        t = self.tasks.take(rows)
        occ = occupancy(states.pos, t.grid**2)
        s = batch_structure(t.goal, states.pos, occ)
        e = len(rows)
        kind = np.full(e, STOP, np.int64)
        cube = np.full(e, -1, np.int64)
        cell = np.full(e, -1, np.int64)
        empty = states.held < 0
        pr = empty & s.heads.any(1)
        kind[pr], cube[pr] = PICK, s.heads.argmax(1)[pr]
        hr = ~empty
        kind[hr] = PLACE
        cell[hr] = t.goal[np.flatnonzero(hr), states.held[hr]]
        return ActionBatch(kind, cube, cell)


class PlannerPolicy:
    """A learned rearrangement planner (online.rearrange.RearrangePlanner) in the harness.

    The relational design decides through its signature table
    (:class:`~neuroplanner.networks.relational_table.SignatureTable`, the same decisions as
    the planner's ``decide_cells`` at a fraction of the cost; ``table=False`` uses
    ``decide_cells`` itself). Other designs use the planner's stateless
    ``act_batch(tasks, states)``. The planner's domain is set to each condition's grid.
    """

    def __init__(self, planner: Any, name: str, table: bool = True) -> None:
        self.planner, self.name, self.use_table = planner, name, table
        self._table: Any = None
        self._table_of: Any = None

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.tasks = tasks
        self.planner.domain = tasks.domain
        self.cells = getattr(self.planner, "fast", None) is not None and hasattr(
            self.planner, "decide_cells"
        )
        self.table = None
        if self.cells and self.use_table:
            from neuroplanner.networks.relational_table import SignatureTable, goal_owner

            if self._table_of is not self.planner.fast:
                self._table, self._table_of = SignatureTable(self.planner.fast), self.planner.fast
            self.table = self._table
            self.owner = goal_owner(tasks.goal, tasks.grid)

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        t = self.tasks.take(rows)
        if self.table is not None:
            return _table_decide(self.table, t, states, self.owner[rows])
        if self.cells:
            kind, cube, cell = self.planner.decide_cells(t.goal, t.buffer, states.pos, states.held)
            return ActionBatch(np.asarray(kind), np.asarray(cube), np.asarray(cell))
        g = t.grid
        tasks = [t.task(i) for i in range(len(rows))]
        acts = self.planner.act_batch(tasks, [states.state(i, g) for i in range(len(rows))])
        return ActionBatch.of(acts, g)

    def bound(self, domain: Domain) -> StepPolicy:
        """The planner's batch-1 API on ``domain`` (``reset(task)``, ``act(state)``)."""
        return _Bound(self.planner, domain)


def _table_decide(table: Any, t: TaskBatch, states: StateBatch, owner: np.ndarray) -> ActionBatch:
    """The planner's decisions through its signature table (networks.relational_table), with
    the argmax of ``RearrangePlanner.decide_cells``."""
    from neuroplanner.networks.relational import first_best
    from neuroplanner.online.crowded import crowded_place

    n = t.n_cubes
    logits, cand = table.grid_logits(states.pos, states.held, t.goal, t.buffer, t.grid, owner)
    best = first_best(logits)
    kind = np.where(best < n, PICK, PLACE)
    kind[best == n] = STOP
    cube = np.where(best < n, best, -1)
    c = np.take_along_axis(cand, np.clip(best - n - 1, 0, None)[:, None], 1)[:, 0]
    cell = np.where(best > n, c, -1)
    crowd = crowded_place(t.goal, t.buffer, states.pos, states.held, cand, t.grid, cell)
    on = crowd >= 0
    kind[on], cube[on], cell[on] = PLACE, -1, crowd[on]
    return ActionBatch(kind, cube, cell)


class _Bound:
    """A planner's batch-1 API with its domain set at every reset."""

    def __init__(self, planner: Any, domain: Domain) -> None:
        self.planner, self.domain = planner, domain
        self.name = str(getattr(planner, "name", "planner"))

    def reset(self, task: Task) -> None:
        self.planner.reset(task, self.domain)

    def act(self, observation: State) -> Action:
        return self.planner.act(observation)
