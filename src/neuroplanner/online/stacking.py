"""The learned blocksworld planner: the atoms encoder deciding one action at a time.

:class:`StackPolicy` meets the one policy contract (``name``, ``reset(task)``, ``act(obs)``,
``act_batch``): ``reset`` takes a :class:`~neuroplanner.world.stacking.state.StackTask` (the
goal, given once per episode); ``act`` takes the current
:class:`~neuroplanner.world.stacking.state.StackState` (or an observation that carries one:
``.state``, ``["state"]``, or ``["below"]`` as ``neuroplanner/Stack-v0`` gives), writes it as
ground atoms with the world's own
:func:`~neuroplanner.world.stacking.state.atoms`, and returns the applicable action (the
world's :func:`~neuroplanner.world.stacking.state.applicable_actions`) or done with the highest
logit. Done is the network's call too; the world's ``is_goal`` is consulted only as the shield:
a done the network gives on an unsolved state is replaced by its best applicable action and
counted in :attr:`StackPolicy.vetoed` (``bench/bench_stacking_planner.py --scan`` counts how
often the network alone would have said done there).

:func:`load_stack_policy` reads a model directory or a shipped model's name (``blocksworld``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.atoms import AtomConfig, AtomGraph, NumpyAtomNet, encode_atoms
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackAction,
    StackState,
    StackTask,
    applicable_actions,
    apply,
    atoms,
    goal_atoms,
    is_goal,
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


def step_with_failures(
    s: StackState, a: StackAction, p: float, q: float, rng: np.random.Generator
) -> StackState:
    """The thesis's failures, for training and benches where no env runs: a pick fails with
    ``p`` (the block stays), a put or stack fails with ``p`` (the block falls onto the table);
    then with ``q`` a clear block (not the held one) moves onto the table or another clear
    block."""
    if a.op == Op.DONE:
        return s
    lift = a.op in (Op.PICKUP, Op.UNSTACK)
    fail = rng.random() < p
    nxt = apply(s, a) if not fail else s if lift else apply(s, StackAction(Op.PUTDOWN, a.block))
    if q > 0 and rng.random() < q:
        tops = [i for i in nxt.tops() if nxt.below[i] != HELD]
        if tops:
            x = tops[int(rng.integers(len(tops)))]
            dests = [TABLE] + [y for y in tops if y != x]
            d = dests[int(rng.integers(len(dests)))]
            below = list(nxt.below)
            below[x] = d
            nxt = StackState(tuple(below))
    return nxt


def _state_of(obs: Any) -> StackState:
    if isinstance(obs, StackState):
        return obs
    st = obs.get("state") if isinstance(obs, Mapping) else getattr(obs, "state", None)
    if isinstance(st, StackState):
        return st
    if isinstance(obs, Mapping) and "below" in obs:  # the Stack-v0 env's array observation
        return StackState(tuple(int(v) for v in obs["below"]))
    raise NeuroplannerError(f"cannot read a blocksworld state from {type(obs).__name__}")


class StackPolicy:
    """The atoms network as a planner (numpy inference, one decision per call)."""

    def __init__(
        self, net: NumpyAtomNet, meta: dict, name: str = "atoms", warm: float | None = None
    ) -> None:
        self.net = net
        self.meta = meta
        self._name = name
        self.warm = warm
        """None: every decision runs the model's rounds from zero embeddings (the model's
        definition). A tolerance: start from the last decision's embeddings and stop once no
        entry moves more than it in a round (at most the model's rounds) — a fixed-point
        shortcut, measured against the definition in ``bench/bench_stacking_planner.py``."""
        self.task: StackTask | None = None
        self.vetoed = 0
        self.avoided = 0
        """Decisions where the best action led back to a state seen this episode and the
        best action that does not was taken instead (the loop guard)."""
        self.rounds_run = 0
        self._h: np.ndarray | None = None
        self._seen: set[tuple[int, ...]] = set()
        self._expect: tuple[int, ...] | None = None

    @property
    def name(self) -> str:
        return self._name

    def reset(self, task: StackTask) -> None:
        if not isinstance(task, StackTask):
            raise NeuroplannerError(f"a blocksworld policy resets on a StackTask, not {task!r}")
        self.task = task
        self.goal = GoalArrays(task)
        self.vetoed = 0
        self.avoided = 0
        self.rounds_run = 0
        self._h = None
        self._seen = set()
        self._expect = None

    def scores(
        self, s: StackState, rounds: int | None = None
    ) -> tuple[list[StackAction], np.ndarray, float]:
        """The applicable actions of ``s``, their logits, and the done logit."""
        if self.task is None:
            raise NeuroplannerError("act() before reset(task)")
        acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
        g = stack_graph(self.net.cfg, self.task, s, self.goal)
        cands = [schema_of(self.net.cfg, a) for a in acts]
        if self.warm is not None and rounds is None and self._h is not None:
            h, used = self.net.embed(g, h0=self._h, tol=self.warm)
        else:
            h, used = self.net.embed(g, rounds)
        self._h = h if self.warm is not None else None
        self.rounds_run += used
        lg, done = self.net.readout(h, g, cands)
        return acts, lg, done

    def act(self, obs: Any) -> StackAction:
        """The best applicable action, or done. Two guards, neither knowing Blocksworld:
        done only where the world says the goal holds (the shield), and the loop guard —
        an action whose successor is a state already seen since the last surprise (a failure
        or a disturbance: the state is not the one the last action should have made) is
        taken only when every action's is (a plan that revisits a state wasted the moves in
        between; after a failure, trying again is no loop)."""
        s = _state_of(obs)
        if self._expect is not None and s.below != self._expect:
            self._seen = set()  # a failure or a disturbance: a retry is no loop
        self._seen.add(s.below)
        acts, lg, done = self.scores(s)
        if not acts or (done >= lg.max() and self.task is not None and is_goal(self.task, s)):
            return StackAction(Op.DONE)
        if done >= lg.max():
            self.vetoed += 1
        order = np.argsort(-lg, kind="stable")
        pick = acts[int(order[0])]
        for rank, i in enumerate(order):
            if apply(s, acts[int(i)]).below not in self._seen:
                self.avoided += rank > 0
                pick = acts[int(i)]
                break
        self._expect = apply(s, pick).below
        return pick

    def act_batch(self, obs_list: Sequence[Any]) -> list[StackAction]:
        return [self.act(o) for o in obs_list]


def load_stack_policy(
    path_or_name: Path | str = "blocksworld", warm: float | None = None
) -> StackPolicy:
    """The planner of a model directory, or of a model shipped in the package by name
    (``warm``: see :attr:`StackPolicy.warm`)."""
    from neuroplanner.training.checkpoint import shipped
    from neuroplanner.training.stacking import load

    path = Path(path_or_name)
    if not path.exists() and len(path.parts) == 1 and shipped(path.name).is_dir():
        path = shipped(path.name)
    net, meta = load(path)
    return StackPolicy(NumpyAtomNet(net), meta, name=f"atoms:{path.name}", warm=warm)
