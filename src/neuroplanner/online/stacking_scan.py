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
holds the two equal). The readout runs batched too, as a screen: a state whose best action
stands more than :data:`SCREEN` above done is not done; every other state's embeddings go
through the planner's own :meth:`~neuroplanner.online.stacking.StackPolicy.decide` (readout,
loop-guard ranks, numpy's logits on a near tie), so the decision is the planner's. On the
numpy engine (BLAS's bits depend on the matrix's shape) every state runs alone.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from neuroplanner.networks.atoms import AtomConfig, AtomGraph
from neuroplanner.networks.atoms_stacking import GoalArrays, stack_graph
from neuroplanner.online.stacking import StackPolicy
from neuroplanner.world.stacking.state import (
    HELD,
    TABLE,
    Op,
    StackState,
    StackTask,
    applicable_actions,
    block_names,
)

MAX_OBJECTS = 1 << 16
"""Most objects in one batched pass."""
SCREEN = 0.05
"""A state whose batched readout puts its best action this far above done is not done: the
batched and the per-state readout differ by ~1e-5, and the C engine's logits by as much from
numpy's (``TIE`` is 1e-3); every other state is decided by the planner's own ``decide``."""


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


def _margins(
    pol: StackPolicy,
    items: Sequence[tuple[StackTask, StackState]],
    graphs: Sequence[AtomGraph],
    hs: Sequence[np.ndarray],
) -> np.ndarray:
    """Per state, its best action's logit minus its done logit, by the planner's readout
    batched over the states (each head and the done MLP one product for all: the same
    weights, numpy's sums in another order, so within ~1e-5 of the per-state readout)."""
    net, d = pol.net, pol.net.cfg.hidden
    gl = np.stack([np.concatenate([np.maximum(h.max(0), -1.0), g.nullary])
                   for g, h in zip(graphs, hs, strict=True)])  # (S, d + Z)  # fmt: skip
    done = net._run(net.done, gl)[:, 0]
    best = np.full(len(items), -np.inf, np.float32)
    rows: dict[int, list[np.ndarray]] = {}
    owner: dict[int, list[np.ndarray]] = {}
    off = np.cumsum([0, *(g.n for g in graphs)])
    for k, (_task, s) in enumerate(items):
        acts = [a for a in applicable_actions(s) if a.op != Op.DONE]
        schema, args = pol._cands(acts)
        for si in np.unique(schema).tolist():
            m = schema == si
            rows.setdefault(si, []).append(args[m] + off[k])
            owner.setdefault(si, []).append(np.full(int(m.sum()), k))
    h_all = np.concatenate(list(hs)) if hs else np.zeros((0, d), np.float32)
    for si, parts in rows.items():
        ar = net.cfg.schemas[si][1]
        args, who = np.concatenate(parts), np.concatenate(owner[si])
        x = np.concatenate([*(h_all[args[:, j]] for j in range(ar)), gl[who]], 1)
        np.maximum.at(best, who, net._run(net.heads[si], x)[:, 0])
    out: np.ndarray = best - done
    return out


def says_done(pol: StackPolicy, items: Sequence[tuple[StackTask, StackState]]) -> list[bool]:
    """For each (task, state), whether the network alone says done there (its done logit at
    least its best action's, as :meth:`StackPolicy.decide` decides it). On a C engine a state
    whose batched readout puts the best action more than :data:`SCREEN` above done is not
    done (no rounding flips that); every other state goes through ``decide``. Resets ``pol``."""
    if pol._native is None:
        flags = []
        for task, s in items:
            pol.reset(task)
            _acts, lg, done, _rank = pol.decide(s)
            flags.append(bool(done >= lg.max(initial=-np.inf)))
        return flags
    graphs = [stack_graph(pol.net.cfg, task, s, GoalArrays(task)) for task, s in items]
    hs = embed_many(pol, graphs)
    margin = _margins(pol, items, graphs, hs)
    flags = [False] * len(items)
    for k in np.flatnonzero(~(margin > SCREEN)).tolist():
        (task, s), g, h = items[k], graphs[k], hs[k]
        pol.reset(task)
        _acts, lg, done, _rank = pol.decide(s, given=(g, h))
        flags[k] = bool(done >= lg.max(initial=-np.inf))
    return flags


def draw(n: int, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` goals and states of ``n`` blocks as (count, n) ``below`` arrays, drawn as
    :func:`~neuroplanner.world.stacking.generate.random_task`'s goal and ``random_state(n,
    rng, held=...)`` with a held block half the time draw them (a uniform order cut into
    towers, each block starting a new one with probability p ~ U[0, 0.6]), in numpy: the same
    distribution, not the same stream."""
    return _below(n, count, rng, 0.0), _below(n, count, rng, 0.5)


def _below(n: int, count: int, rng: np.random.Generator, held: float) -> np.ndarray:
    p = rng.uniform(0.0, 0.6, count)
    order = np.argsort(rng.random((count, n)), axis=1, kind="stable")
    hold = rng.random(count) < held
    new = rng.random((count, n)) < p[:, None]
    new[:, 0] = True
    if n > 1:
        new[hold, 1] = True  # after the held block the next one starts a tower
    below = np.full((count, n), TABLE, np.int64)
    r, k = np.nonzero(~new)
    below[r, order[r, k]] = order[r, k - 1]
    rows = np.flatnonzero(hold)
    below[rows, order[rows, 0]] = HELD
    return below


def _chains(succ: np.ndarray) -> np.ndarray:
    """Per row, the longest chain of a functional relation (``succ``: (C, n), -1 for none),
    by pointer jumping: ``atoms_stacking._chain`` on every row at once."""
    dist = (succ >= 0).astype(np.int64)
    nxt = succ.copy()
    rows = np.arange(succ.shape[0])[:, None]
    while True:
        m = nxt >= 0
        if not m.any():
            return dist.max(1, initial=0)
        safe = np.where(m, nxt, 0)
        dist = dist + np.where(m, dist[rows, safe], 0)
        nxt = np.where(m, nxt[rows, safe], -1)


def rounds_of(cfg: AtomConfig, goal: np.ndarray, below: np.ndarray) -> np.ndarray:
    """Each row's rounds, as ``stack_graph`` counts them: the longest chain of ``on`` in the
    state, in the goal where it holds and where it does not, plus ``extra_rounds``."""
    gon = goal >= 0
    ach = gon & (below == goal)
    succ = [
        np.where(below >= 0, below, -1),
        np.where(ach, goal, -1),
        np.where(gon & ~ach, goal, -1),
    ]
    out: np.ndarray = np.max([_chains(x) for x in succ], 0) + cfg.extra_rounds
    return out


def graphs_of(cfg: AtomConfig, goal: np.ndarray, below: np.ndarray) -> tuple[AtomGraph, np.ndarray]:
    """The union of the graphs ``stack_graph`` builds for each row (a complete goal, a state;
    one hand bit for all rows), objects row by row, and each row's rounds. Its rounds are the
    largest row's: split rows by rounds before running it (``tests/test_stacking_scan.py``
    holds each row's part equal to ``stack_graph``'s graph)."""
    c, n = below.shape
    on = below >= 0
    holding = below == HELD
    covered = np.zeros((c, n), bool)
    rr, ii = np.nonzero(on)
    covered[rr, below[rr, ii]] = True
    clear = ~covered & ~holding
    gon = goal >= 0
    ach = gon & (below == goal)
    miss = gon & ~ach
    edges = []
    for m, to in ((on, below), (ach, goal), (miss, goal)):
        r, i = np.nonzero(m)
        edges.append((r * n + i, r * n + to[r, i]))
    gcovered = np.zeros((c, n), bool)
    rr, ii = np.nonzero(gon)
    gcovered[rr, goal[rr, ii]] = True
    gclear, gtable, ontable = ~gcovered, goal == TABLE, below == TABLE
    z = np.zeros((c, n), bool)
    unary = np.stack(
        [ontable, clear, holding, gtable & ontable, gtable & ~ontable, gclear & clear,
         gclear & ~clear, z, z], 2,
    ).reshape(c * n, 9).astype(np.float32)  # fmt: skip
    rounds = rounds_of(cfg, goal, below)
    hand = float(not holding.any())
    if holding.any() and not holding.any(1).all():
        raise ValueError("graphs_of: one hand bit for all rows")
    nullary = np.array([hand, 0.0, 0.0], np.float32)
    return AtomGraph(c * n, edges, unary, nullary, int(rounds.max()), [True] * 3), rounds


def _candidates(ix: dict[Op, int], below: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every row's applicable actions as (schema, args (A, 2) in union objects, row), the
    order aside (``applicable_actions``' set)."""
    c, n = below.shape
    base = np.arange(c)[:, None] * n
    holding = below == HELD
    covered = np.zeros((c, n), bool)
    rr, ii = np.nonzero(below >= 0)
    covered[rr, below[rr, ii]] = True
    clear = ~covered & ~holding
    r, i = np.nonzero(clear)
    if holding.any():  # every row holds a block: putdown, and stack onto each clear block
        held = np.argmax(holding, 1)
        rows = np.concatenate([np.arange(c), r])
        schema = np.concatenate([np.full(c, ix[Op.PUTDOWN]), np.full(r.size, ix[Op.STACK])])
        first = np.concatenate([held, held[r]]) + base[rows, 0]
        second = np.concatenate([np.full(c, -1), i + base[r, 0]])
    else:
        on_table = below[r, i] == TABLE
        rows = r
        schema = np.where(on_table, ix[Op.PICKUP], ix[Op.UNSTACK])
        first = i + base[r, 0]
        second = np.where(on_table, -1, below[r, i] + base[r, 0])
    return schema, np.stack([first, second], 1), rows


def scan(pol: StackPolicy, n: int, states: int, seed: int, chunk: int | None = None) -> dict:
    """``states`` random legal states of ``n`` blocks (:func:`draw` at seed ``seed + n``: a
    random complete goal, a random state, half of them holding a block) and the unsolved ones
    where the network says done. On a C engine all in batches (the rounds bit for bit the
    planner's, the readout a screen, the states near done through the planner's
    :meth:`~StackPolicy.decide`); on numpy one state at a time (:func:`says_done`).
    ``chunk``: states drawn at a time (default ~2·10⁶ objects)."""
    chunk = max(1, 2_000_000 // n) if chunk is None else chunk
    rng = np.random.default_rng(seed + n)
    unsolved = said = decided = 0
    c0, t0 = time.process_time(), time.perf_counter()
    left = states
    names = block_names(n)
    while left > 0:
        goal, below = draw(n, min(chunk, left), rng)
        left -= below.shape[0]
        keep = ~((below == goal).all(1))  # a complete goal holds iff the state is it
        goal, below = goal[keep], below[keep]
        unsolved += below.shape[0]
        if pol._native is None:
            items = [
                (StackTask(names, StackState(tuple(g)), tuple(g)), StackState(tuple(b)))
                for g, b in zip(goal.tolist(), below.tolist(), strict=True)
            ]
            said += sum(says_done(pol, items))
            decided += len(items)
            continue
        for hand in (False, True):
            rows = np.flatnonzero((below == HELD).any(1) == hand)
            if rows.size == 0:
                continue
            rounds = rounds_of(pol.net.cfg, goal[rows], below[rows])
            for t in np.unique(rounds).tolist():
                group = rows[rounds == t]
                per = max(1, MAX_OBJECTS // n)
                for j in range(0, group.size, per):
                    part = group[j : j + per]
                    s_, d_ = _scan_part(pol, goal[part], below[part], t)
                    said += s_
                    decided += d_
    return {"n": n, "states": states, "unsolved_states": unsolved, "network_done": said,
            "decided_alone": decided, "engine": pol.engine,
            "cpu_seconds": round(time.process_time() - c0, 1),
            "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip


def _scan_part(
    pol: StackPolicy, goal: np.ndarray, below: np.ndarray, rounds: int
) -> tuple[int, int]:
    """One batch of rows of one round count and hand bit: (says done, decided alone)."""
    assert pol._native is not None
    c, n = below.shape
    g, per_row = graphs_of(pol.net.cfg, goal, below)
    assert (per_row == rounds).all()
    h, _ = pol._native.embed(g)
    net = pol.net
    hr = h.reshape(c, n, -1)
    gl = np.concatenate([np.maximum(hr.max(1), -1.0), np.broadcast_to(g.nullary, (c, 3))], 1)
    done = net._run(net.done, gl)[:, 0]
    schema, args, who = _candidates(pol._ix, below)
    best = np.full(c, -np.inf, np.float32)
    for si in np.unique(schema).tolist():
        m = schema == si
        ar = net.cfg.schemas[si][1]
        x = np.concatenate([*(h[args[m, j]] for j in range(ar)), gl[who[m]]], 1)
        np.maximum.at(best, who[m], net._run(net.heads[si], x)[:, 0])
    near = np.flatnonzero(~(best - done > SCREEN))
    said = 0
    names = block_names(n)
    for k in near.tolist():
        gk = tuple(goal[k].tolist())
        task = StackTask(names, StackState(gk), gk)
        s = StackState(tuple(below[k].tolist()))
        pol.reset(task)
        one = stack_graph(net.cfg, task, s, pol.goal)
        _acts, lg, dn, _rank = pol.decide(s, given=(one, hr[k].copy()))
        said += int(dn >= lg.max(initial=-np.inf))
    return said, int(near.size)
