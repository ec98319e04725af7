"""The done scan, batched: on how many unsolved states would the network alone say done?

The learned blocksworld planner's done is the network's call (the world's ``is_goal`` is only
the shield that vetoes a wrong one, :class:`~neuroplanner.online.stacking.StackPolicy`); the
issue's target is 0 such states in 10⁶ random legal states per size. One state at a time the
scan is Python-bound (a graph of 10 objects is ~1 ms of calls), so :func:`says_done` runs the
rounds of many states as one graph: the disjoint union of states with the same round count and
the same nullary bits (the C rounds take one nullary vector and one round count per pass).
Each object's embedding in the union is the one the planner's C pass computes for its own
state, bit for bit: the C rounds compute every object by one function of its own atoms, in
atom order, and the union keeps each state's atoms in order (``tests/test_stacking_scan.py``
holds the two equal). Each state's embeddings then go through the planner's own
:meth:`~neuroplanner.online.stacking.StackPolicy.decide` (readout, loop-guard ranks, numpy's
logits on a near tie), so the decision is the planner's. On the numpy engine (BLAS's bits
depend on the matrix's shape) every state runs alone.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from neuroplanner.networks.atoms import AtomGraph
from neuroplanner.networks.atoms_stacking import GoalArrays, stack_graph
from neuroplanner.online.stacking import StackPolicy
from neuroplanner.world.stacking.generate import random_state, random_task
from neuroplanner.world.stacking.state import StackState, StackTask, is_goal

MAX_OBJECTS = 1 << 16
"""Most objects in one batched pass."""


def union(graphs: Sequence[AtomGraph]) -> AtomGraph:
    """The disjoint union of graphs with the same rounds and nullary bits: objects in graph
    order, each relation's atoms in graph order then each graph's own order."""
    g0 = graphs[0]
    if any(g.rounds != g0.rounds or g.nullary.tobytes() != g0.nullary.tobytes() for g in graphs):
        raise ValueError("a union needs one round count and one nullary vector")
    off = np.cumsum([0, *(g.n for g in graphs)])
    edges = [
        (
            np.concatenate([g.edges[r][0] + o for g, o in zip(graphs, off, strict=False)]),
            np.concatenate([g.edges[r][1] + o for g, o in zip(graphs, off, strict=False)]),
        )
        for r in range(len(g0.edges))
    ]
    unary = np.concatenate([g.unary for g in graphs])
    unique = [all(g.unique[r] for g in graphs) for r in range(len(g0.unique))]
    return AtomGraph(int(off[-1]), edges, unary, g0.nullary, g0.rounds, unique)


def embed_many(pol: StackPolicy, graphs: Sequence[AtomGraph]) -> list[np.ndarray]:
    """Each graph's embeddings after its own rounds by the policy's C rounds, in batches
    (grouped by rounds and nullary bits, at most :data:`MAX_OBJECTS` objects a pass)."""
    if pol._native is None:
        raise ValueError("batched passes need a C engine (native or incremental)")
    out: list[np.ndarray | None] = [None] * len(graphs)
    groups: dict[tuple[int, bytes], list[int]] = {}
    for i, g in enumerate(graphs):
        groups.setdefault((g.rounds, g.nullary.tobytes()), []).append(i)
    for members in groups.values():
        start = 0
        while start < len(members):
            stop, objects = start, 0
            while stop < len(members) and (stop == start or objects + graphs[members[stop]].n
                                           <= MAX_OBJECTS):  # fmt: skip
                objects += graphs[members[stop]].n
                stop += 1
            part = members[start:stop]
            h, _ = pol._native.embed(union([graphs[i] for i in part]))
            at = 0
            for i in part:
                out[i] = h[at : at + graphs[i].n]
                at += graphs[i].n
            start = stop
    return [h for h in out if h is not None]


def says_done(pol: StackPolicy, items: Sequence[tuple[StackTask, StackState]]) -> list[bool]:
    """For each (task, state), whether the network alone says done there (its done logit at
    least its best action's, as :meth:`StackPolicy.decide` decides it). Resets ``pol``."""
    if pol._native is None:
        flags = []
        for task, s in items:
            pol.reset(task)
            _acts, lg, done, _rank = pol.decide(s)
            flags.append(bool(done >= lg.max(initial=-np.inf)))
        return flags
    goals = [GoalArrays(task) for task, _ in items]
    graphs = [
        stack_graph(pol.net.cfg, task, s, ga) for (task, s), ga in zip(items, goals, strict=True)
    ]
    hs = embed_many(pol, graphs)
    flags = []
    for (task, s), g, h in zip(items, graphs, hs, strict=True):
        pol.reset(task)
        _acts, lg, done, _rank = pol.decide(s, given=(g, h))
        flags.append(bool(done >= lg.max(initial=-np.inf)))
    return flags


def scan(pol: StackPolicy, n: int, states: int, seed: int, chunk: int = 4096) -> dict:
    """``states`` random legal states of ``n`` blocks (a random task's goal, a random state,
    half of them holding a block; the generator at seed ``seed + n``, drawn in this order as
    the bench always drew them) and the unsolved ones where the network says done."""
    rng = np.random.default_rng(seed + n)
    unsolved = said = 0
    c0, t0 = time.process_time(), time.perf_counter()
    left = states
    while left > 0:
        items = []
        for _ in range(min(chunk, left)):
            task = random_task(n, rng)
            s = random_state(n, rng, held=bool(rng.random() < 0.5))
            if not is_goal(task, s):
                items.append((task, s))
        left -= min(chunk, left)
        unsolved += len(items)
        said += sum(says_done(pol, items))
    return {"n": n, "states": states, "unsolved_states": unsolved, "network_done": said,
            "engine": pol.engine, "cpu_seconds": round(time.process_time() - c0, 1),
            "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
