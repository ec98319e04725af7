"""The stacking world's states as graphs of the atoms encoder: one task's ground atoms.

:func:`encode` writes a state and its task's goal as ground atoms with the world's own
:func:`~neuroplanner.world.stacking.state.atoms` and
:func:`~neuroplanner.world.stacking.state.goal_atoms` and reads them with the generic
:func:`~neuroplanner.networks.atoms.encode_atoms`; :func:`stack_graph` builds the same graph
from the state's arrays (faster; a test holds the two equal); :func:`schema_of` names a world
action's PDDL schema and objects for the action head.
"""

from __future__ import annotations

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import AtomConfig, AtomGraph, encode_atoms
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    atoms,
    goal_atoms,
)

SCHEMA_OF_OP = {
    Op.PICKUP: "pickup",
    Op.PUTDOWN: "putdown",
    Op.STACK: "stack",
    Op.UNSTACK: "unstack",
}
"""The PDDL schema each world action grounds (``stack(x, y)``: x onto y)."""


def encode(
    model: AtomConfig, task: StackTask, s: StackState, extra: int | None = None
) -> AtomGraph:
    """The atoms graph of state ``s`` under ``task``'s goal (both as ground atoms)."""
    return encode_atoms(model, task.blocks, atoms(s, task.blocks), goal_atoms(task), extra)


DEFAULT = AtomConfig()


def _chain(succ: np.ndarray) -> int:
    """The longest chain of a functional relation (``succ[i]``: the one object ``i`` relates
    to, or -1), by pointer jumping: the same number as :func:`longest_chain` there."""
    dist = (succ >= 0).astype(np.int64)
    nxt = succ.copy()
    while True:
        m = nxt >= 0
        if not m.any():
            return int(dist.max(initial=0))
        d2 = dist.copy()
        d2[m] += dist[nxt[m]]
        n2 = nxt.copy()
        n2[m] = nxt[nxt[m]]
        dist, nxt = d2, n2


class GoalArrays:
    """A task's goal as arrays, computed once per episode for :func:`stack_graph`."""

    def __init__(self, task: StackTask) -> None:
        n = task.n
        self.goal = np.array([-3 if g is None else g for g in task.goal], np.int64)
        clear = [a[1] for a in goal_atoms(task) if a[0] == "clear"]
        index = {b: i for i, b in enumerate(task.blocks)}
        self.clear = np.zeros(n, bool)
        self.clear[[index[b] for b in clear]] = True
        self.on = np.flatnonzero(self.goal >= 0)


def stack_graph(
    model: AtomConfig, task: StackTask, s: StackState, goal: GoalArrays, extra: int | None = None
) -> AtomGraph:
    """:func:`encode` without writing atoms out: the same graph from the state's arrays
    (a copy, not a definition: ``tests/test_stacking_planner.py`` holds the two equal). Only
    for the default vocabulary (:data:`DEFAULT`); other vocabularies go through atoms."""
    if (model.predicates, model.goal_predicates) != (DEFAULT.predicates, DEFAULT.goal_predicates):
        return encode(model, task, s, extra)
    n = s.n
    below = np.array(s.below, np.int64)
    idx = np.arange(n)
    on = below >= 0
    ontable, holding = below == TABLE, below == HELD
    covered = np.zeros(n, bool)
    covered[below[on]] = True
    clear = ~covered & ~holding
    g = goal.goal
    gon = goal.on
    ach = below[gon] == g[gon]
    edges = [
        (idx[on], below[on]),
        (gon[ach], g[gon[ach]]),
        (gon[~ach], g[gon[~ach]]),
    ]
    gtable = g == TABLE
    # unary order: s:ontable s:clear s:holding, then (g+, g-) of ontable, clear, holding
    unary = np.stack(
        [ontable, clear, holding, gtable & ontable, gtable & ~ontable,
         goal.clear & clear, goal.clear & ~clear, np.zeros(n, bool), np.zeros(n, bool)], 1,
    ).astype(np.float32)  # fmt: skip
    nullary = np.array([float(s.held is None), 0.0, 0.0], np.float32)
    chains = []
    for src, dst in edges:
        succ = np.full(n, -1, np.int64)
        succ[src] = dst
        chains.append(_chain(succ))
    rounds = max(chains) + (model.extra_rounds if extra is None else extra)
    return AtomGraph(n, edges, unary, nullary, rounds, [True, True, True])


def schema_of(model: AtomConfig, a: StackAction) -> tuple[int, tuple[int, ...]]:
    """A world action as (schema index, object args) for the action head."""
    names = [s for s, _ in model.schemas]
    name = SCHEMA_OF_OP[a.op]
    if name not in names:
        raise NeuroplannerError(f"the model has no action schema {name!r}")
    two = a.op in (Op.STACK, Op.UNSTACK)
    return names.index(name), (a.block, a.dest) if two else (a.block,)
