"""A relational encoder over ground atoms: objects as tokens, predicates as relations.

The thesis's domain encoder (§5.0.2: "flexibility regarding the number and types of objects"),
in the style of the relational GNNs of Ståhlberg, Bonet and Geffner (2022). It reads a STRIPS
state the way a PDDL planner does: a set of objects, the state's ground atoms and the goal's
ground atoms, for any predicates of arity 0, 1 or 2 named in :class:`AtomConfig`. Nothing in it
knows Blocksworld: the predicate and action-schema names are configuration.

Relations. Every state predicate ``p`` is one relation type ``s:p``; every goal predicate is two,
``g+:p`` (goal atoms that already hold) and ``g-:p`` (goal atoms that do not) — the goal is its
own set of relations, not a feature of the state. Binary relations pass messages; unary atoms
are bits of their object's update input; nullary atoms are bits shared by every object.

One round (weight-tied, the same weights every round). For every atom ``r(a, b)`` of a binary
relation, ``MLP_r([h_a, h_b])`` gives one message per argument position (to ``a`` and to
``b``); each object sums the messages it receives (per position an object is in at most one
``on`` atom, so the sum is a max there). A gated update keeps every embedding in [-1, 1]
however many rounds run::

    z, c = MLP_u([h, messages, unary bits, nullary bits])
    h <- (1 - sigmoid(z)) * h + sigmoid(z) * tanh(c)

Depth. Whether a block is well placed depends on every block below it, so a fixed number of
rounds cannot decide it for towers taller than that number. The number of rounds here grows
with the instance: ``rounds = L + extra_rounds``, with ``L`` the longest chain (directed path,
in edges) of any one binary relation of the state or the goal (:func:`longest_chain`, the
tower height in Blocksworld; ``n`` when a relation has a cycle). Synchronous message passing
needs ``L`` rounds to carry a fact from one end of a chain to the other; training draws the
extra rounds at random above ``extra_rounds`` so that further rounds leave decisions as they
are (a fixed point, which is what lets the trained rounds count of ≤ 30 blocks stretch to
towers of 488 and more: ``bench/bench_stacking_planner.py --towers`` shows it).

Decisions. A readout ``g = [max over objects of h, nullary bits]``; each applicable ground
action ``schema(x[, y])`` is scored by that schema's ``MLP([h_x, (h_y,) g])`` and "done" by
``MLP_done(g)``. The world says which actions are applicable; the decision is the argmax over
them and done.

:class:`AtomNet` is the torch module (training, batched over packed graphs);
:class:`NumpyAtomNet` runs the same weights in numpy for fast single decisions (a test holds
the two equal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from neuroplanner.errors import NeuroplannerError

Atom = tuple[str, ...]


@dataclass(frozen=True)
class AtomConfig:
    """The encoder's vocabulary and sizes (all of it is saved with the weights)."""

    predicates: tuple[tuple[str, int], ...] = (
        ("on", 2),
        ("ontable", 1),
        ("clear", 1),
        ("holding", 1),
        ("handempty", 0),
    )
    """State predicates (name, arity 0-2); an atom of any other predicate is refused."""
    goal_predicates: tuple[tuple[str, int], ...] = (
        ("on", 2),
        ("ontable", 1),
        ("clear", 1),
        ("holding", 1),
        ("handempty", 0),
    )
    """Goal predicates (name, arity 0-2); each is two relations (achieved, not achieved)."""
    schemas: tuple[tuple[str, int], ...] = (
        ("pickup", 1),
        ("putdown", 1),
        ("stack", 2),
        ("unstack", 2),
    )
    """Action schemas (name, arity 0-2) the head scores; ground actions name their objects."""
    hidden: int = 32
    """Object embedding width."""
    msg_hidden: int = 32
    """Hidden width of every MLP (messages, update, action heads)."""
    extra_rounds: int = 4
    """Rounds beyond the longest chain ``L``: ``rounds = L + extra_rounds``."""
    design: str = "atoms"
    """The design's name in the model registry."""

    def __post_init__(self) -> None:
        for name, ar in (*self.predicates, *self.goal_predicates, *self.schemas):
            if not 0 <= ar <= 2:
                raise NeuroplannerError(f"predicate or schema {name!r} has arity {ar}; 0-2 only")
        if not (1 <= self.hidden <= 4096 and 1 <= self.msg_hidden <= 4096):
            raise NeuroplannerError("hidden and msg_hidden must lie in 1..4096")
        if not 0 <= self.extra_rounds <= 1000:
            raise NeuroplannerError("extra_rounds must lie in 0..1000")

    @property
    def relations(self) -> tuple[tuple[str, int], ...]:
        """Every relation type: ``s:p``, then ``g+:p`` and ``g-:p`` per goal predicate."""
        rel = [(f"s:{p}", a) for p, a in self.predicates]
        for p, a in self.goal_predicates:
            rel += [(f"g+:{p}", a), (f"g-:{p}", a)]
        return tuple(rel)

    @property
    def binary(self) -> tuple[str, ...]:
        return tuple(r for r, a in self.relations if a == 2)

    @property
    def unary(self) -> tuple[str, ...]:
        return tuple(r for r, a in self.relations if a == 1)

    @property
    def nullary(self) -> tuple[str, ...]:
        return tuple(r for r, a in self.relations if a == 0)

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("predicates", "goal_predicates", "schemas"):
            d[k] = [list(x) for x in d[k]]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> AtomConfig:
        d = dict(d)
        for k in ("predicates", "goal_predicates", "schemas"):
            if k in d:
                d[k] = tuple((str(n), int(a)) for n, a in d[k])
        try:
            return cls(**d)
        except TypeError as e:
            raise NeuroplannerError(f"not an atoms model config: {e}") from None


@dataclass
class AtomGraph:
    """One state and goal as index arrays (numpy; no torch): what both networks read."""

    n: int
    edges: list[tuple[np.ndarray, np.ndarray]]  # per binary relation: (first args, second args)
    unary: np.ndarray  # (n, U) float32 bits
    nullary: np.ndarray  # (Z,) float32 bits
    rounds: int
    unique: list[bool] = field(default_factory=list)  # per binary relation: no object twice


def longest_chain(n: int, src: np.ndarray, dst: np.ndarray) -> int:
    """The longest directed path (in edges) of the relation ``src -> dst`` over ``n`` objects;
    ``n`` when it has a cycle (then no chain bounds the depth and ``n`` rounds are used)."""
    if src.size == 0:
        return 0
    indeg = np.bincount(dst, minlength=n)
    out: list[list[int]] = [[] for _ in range(n)]
    for a, b in zip(src.tolist(), dst.tolist(), strict=True):
        out[a].append(b)
    depth = [0] * n
    stack = [i for i in range(n) if indeg[i] == 0]
    seen = 0
    deg = indeg.tolist()
    while stack:
        a = stack.pop()
        seen += 1
        for b in out[a]:
            depth[b] = max(depth[b], depth[a] + 1)
            deg[b] -= 1
            if deg[b] == 0:
                stack.append(b)
    return n if seen < n else max(depth)


def encode_atoms(
    cfg: AtomConfig,
    objects: Sequence[str],
    state: Sequence[Atom],
    goal: Sequence[Atom],
    extra: int | None = None,
) -> AtomGraph:
    """The graph of one state and goal (atoms as tuples: ``('on', 'b1', 'b2')``)."""
    index = {o: i for i, o in enumerate(objects)}
    n = len(objects)
    sset = set(state)
    arity = dict(cfg.relations)
    by_rel: dict[str, list[tuple[int, ...]]] = {r: [] for r, _ in cfg.relations}
    spreds, gpreds = dict(cfg.predicates), dict(cfg.goal_predicates)

    def add(rel: str, atom: Atom, known: dict[str, int]) -> None:
        if atom[0] not in known or known[atom[0]] != len(atom) - 1:
            raise NeuroplannerError(f"atom {atom} has no predicate of that arity in the model")
        try:
            by_rel[rel].append(tuple(index[o] for o in atom[1:]))
        except KeyError as e:
            raise NeuroplannerError(f"atom {atom} names an unknown object {e}") from None

    for a in state:
        add(f"s:{a[0]}", a, spreds)
    for a in goal:
        add(f"{'g+' if a in sset else 'g-'}:{a[0]}", a, gpreds)
    edges, unique = [], []
    for r in cfg.binary:
        arr = np.array(by_rel[r], np.int64).reshape(-1, 2)
        src, dst = arr[:, 0].copy(), arr[:, 1].copy()
        edges.append((src, dst))
        unique.append(bool(np.unique(src).size == src.size and np.unique(dst).size == dst.size))
    unary = np.zeros((n, len(cfg.unary)), np.float32)
    for j, r in enumerate(cfg.unary):
        for (i,) in by_rel[r]:
            unary[i, j] = 1.0
    nullary = np.array([1.0 if by_rel[r] else 0.0 for r in cfg.nullary], np.float32)
    chain = max((longest_chain(n, s, d) for s, d in edges), default=0)
    rounds = chain + (cfg.extra_rounds if extra is None else extra)
    del arity
    return AtomGraph(n, edges, unary, nullary, rounds, unique)


def schema_index(cfg: AtomConfig) -> dict[str, int]:
    return {s: i for i, (s, _) in enumerate(cfg.schemas)}


# --- torch -------------------------------------------------------------------------------------
def _mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, o))


@dataclass
class Packed:
    """A batch of graphs packed into one (torch tensors), with their candidate actions."""

    node_graph: torch.Tensor  # (N,) graph of each object
    node_rounds: torch.Tensor  # (N,) rounds of its graph
    edges: list[tuple[torch.Tensor, torch.Tensor]]
    unary: torch.Tensor  # (N, U)
    nullary: torch.Tensor  # (G, Z)
    cand: list[tuple[torch.Tensor, torch.Tensor]]  # per schema: (args (C, arity), graph (C,))
    graphs: int


def pack(
    graphs: Sequence[AtomGraph],
    cands: Sequence[Sequence[tuple[int, tuple[int, ...]]]],
    cfg: AtomConfig,
) -> tuple[Packed, list[list[tuple[int, int]]]]:
    """Pack graphs and their candidates (schema index, object args); also, per graph, where
    each candidate's logit lands: (schema, row in that schema's block)."""
    off = 0
    node_graph, node_rounds, unary = [], [], []
    edges: list[tuple[list[np.ndarray], list[np.ndarray]]] = [([], []) for _ in cfg.binary]
    cargs: list[list[tuple[int, ...]]] = [[] for _ in cfg.schemas]
    cgraph: list[list[int]] = [[] for _ in cfg.schemas]
    where: list[list[tuple[int, int]]] = []
    for gi, (g, cs) in enumerate(zip(graphs, cands, strict=True)):
        node_graph.append(np.full(g.n, gi))
        node_rounds.append(np.full(g.n, g.rounds))
        unary.append(g.unary)
        for k, (s, d) in enumerate(g.edges):
            edges[k][0].append(s + off)
            edges[k][1].append(d + off)
        w = []
        for si, args in cs:
            w.append((si, len(cargs[si])))
            cargs[si].append(tuple(a + off for a in args))
            cgraph[si].append(gi)
        where.append(w)
        off += g.n
    ar = [a for _, a in cfg.schemas]
    cand = [
        (
            torch.tensor(np.array(cargs[s], np.int64).reshape(-1, ar[s])),
            torch.tensor(np.array(cgraph[s], np.int64)),
        )
        for s in range(len(cfg.schemas))
    ]
    p = Packed(
        torch.from_numpy(np.concatenate(node_graph)),
        torch.from_numpy(np.concatenate(node_rounds)),
        [
            (torch.from_numpy(np.concatenate(s)), torch.from_numpy(np.concatenate(d)))
            for s, d in edges
        ],
        torch.from_numpy(np.concatenate(unary)),
        torch.from_numpy(np.stack([g.nullary for g in graphs])),
        cand,
        len(graphs),
    )
    return p, where


class AtomNet(nn.Module):
    """The encoder and action heads in torch, over a :class:`Packed` batch."""

    def __init__(self, cfg: AtomConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d, m = cfg.hidden, cfg.msg_hidden
        u, z = len(cfg.unary), len(cfg.nullary)
        self.msg = nn.ModuleList([_mlp(2 * d, m, 2 * d) for _ in cfg.binary])
        self.update = _mlp(2 * d + u + z, m, 2 * d)
        self.heads = nn.ModuleList([_mlp(a * d + d + z, m, 1) for _, a in cfg.schemas])
        self.done = _mlp(d + z, m, 1)

    def embed(self, p: Packed, rounds: int | None = None, noise: float = 0.0) -> torch.Tensor:
        """(N, d) object embeddings after each graph's own rounds (``rounds`` overrides);
        ``noise``: std of Gaussian noise added after every round (training only)."""
        d = self.cfg.hidden
        n = p.node_graph.shape[0]
        h = torch.zeros(n, d)
        zn = p.nullary[p.node_graph]
        t_max = int(p.node_rounds.max()) if rounds is None else rounds
        for t in range(t_max):
            agg = torch.zeros(n, d)
            for mlp, (s, e) in zip(self.msg, p.edges, strict=True):
                if s.numel() == 0:
                    continue
                msg = mlp(torch.cat([h[s], h[e]], 1))
                agg = agg.index_add(0, s, msg[:, :d]).index_add(0, e, msg[:, d:])
            zc = self.update(torch.cat([h, agg, p.unary, zn], 1))
            gate = torch.sigmoid(zc[:, :d])
            new = (1 - gate) * h + gate * torch.tanh(zc[:, d:])
            if noise > 0:
                new = new + noise * torch.randn_like(new)
            if rounds is None:
                new = torch.where((t < p.node_rounds)[:, None], new, h)
            h = new
        return h

    def forward(
        self, p: Packed, rounds: int | None = None, noise: float = 0.0
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Per schema, the logits of its candidates (C_s,); the done logits (G,)."""
        h = self.embed(p, rounds, noise)
        d = self.cfg.hidden
        pool = torch.full((p.graphs, d), -1.0).scatter_reduce(
            0, p.node_graph[:, None].expand(-1, d), h, "amax", include_self=True
        )
        g = torch.cat([pool, p.nullary], 1)
        out = []
        for head, (args, gr) in zip(self.heads, p.cand, strict=True):
            if args.shape[0] == 0:
                out.append(torch.zeros(0))
                continue
            x = torch.cat([h[args].reshape(args.shape[0], -1), g[gr]], 1)
            out.append(head(x)[:, 0])
        return out, self.done(g)[:, 0]


# --- numpy ---------------------------------------------------------------------------------------
class NumpyAtomNet:
    """:class:`AtomNet`'s weights run in numpy (float32) for one graph at a time."""

    def __init__(self, net: AtomNet) -> None:
        self.cfg = net.cfg
        sd = {k: v.detach().numpy().astype(np.float32) for k, v in net.state_dict().items()}
        self.msg = [self._mlp(sd, f"msg.{k}") for k in range(len(net.msg))]
        self.update = self._mlp(sd, "update")
        self.heads = [self._mlp(sd, f"heads.{k}") for k in range(len(net.heads))]
        self.done = self._mlp(sd, "done")

    @staticmethod
    def _mlp(sd: dict[str, np.ndarray], p: str) -> tuple[np.ndarray, ...]:
        return (sd[f"{p}.0.weight"].T.copy(), sd[f"{p}.0.bias"], sd[f"{p}.2.weight"].T.copy(),
                sd[f"{p}.2.bias"])  # fmt: skip

    @staticmethod
    def _run(w: tuple[np.ndarray, ...], x: np.ndarray) -> np.ndarray:
        y = x @ w[0]
        y += w[1]
        np.maximum(y, 0, out=y)
        out: np.ndarray = y @ w[2] + w[3]
        return out

    def embed(
        self,
        g: AtomGraph,
        rounds: int | None = None,
        h0: np.ndarray | None = None,
        tol: float | None = None,
    ) -> tuple[np.ndarray, int]:
        """(n, d) embeddings after ``rounds`` rounds (default: the graph's own) from ``h0``
        (default: zeros), and the rounds run; with ``tol``, stop early once no entry moved
        more than ``tol`` in a round (a fixed point to that tolerance)."""
        d, m = self.cfg.hidden, self.cfg.msg_hidden
        h = np.zeros((g.n, d), np.float32) if h0 is None else h0.astype(np.float32, copy=True)
        zn = np.broadcast_to(g.nullary, (g.n, g.nullary.size))
        wu = self.update
        # the update's first layer split by input block: the bits' part is the same every round
        w_h, w_a, w_b = wu[0][:d], wu[0][d : 2 * d], wu[0][2 * d :]
        const = np.concatenate([g.unary, zn], 1) @ w_b + wu[1]
        live = [k for k, (s, _) in enumerate(g.edges) if s.size]
        # every live relation's first layer, per argument position, in one matmul of h
        w1 = np.concatenate([np.concatenate([self.msg[k][0][:d], self.msg[k][0][d:]], 1)
                             for k in live] or [np.zeros((d, 0), np.float32)], 1)  # fmt: skip
        t_max = g.rounds if rounds is None else rounds
        t = 0
        while t < t_max:
            p = h @ w1  # (n, 2 m per live relation)
            agg = np.zeros((g.n, d), np.float32)
            for j, k in enumerate(live):
                s, e = g.edges[k]
                _b1, w2, b2 = self.msg[k][1], self.msg[k][2], self.msg[k][3]
                y = p[s, 2 * m * j : 2 * m * j + m]
                y += p[e, 2 * m * j + m : 2 * m * (j + 1)]
                y += _b1
                np.maximum(y, 0, out=y)
                msg = y @ w2
                msg += b2
                if g.unique[k]:
                    agg[s] += msg[:, :d]
                    agg[e] += msg[:, d:]
                else:
                    np.add.at(agg, s, msg[:, :d])
                    np.add.at(agg, e, msg[:, d:])
            y = h @ w_h
            y += agg @ w_a
            y += const
            np.maximum(y, 0, out=y)
            zc = y @ wu[2]
            zc += wu[3]
            gate = 1.0 / (1.0 + np.exp(-zc[:, :d]))
            step = gate * (np.tanh(zc[:, d:]) - h)
            h += step
            t += 1
            if tol is not None and float(np.abs(step).max(initial=0.0)) <= tol:
                break
        return h, t

    def readout(
        self, h: np.ndarray, g: AtomGraph, cands: Sequence[tuple[int, tuple[int, ...]]]
    ) -> tuple[np.ndarray, float]:
        """The logits of ``cands`` (schema index, object args) and of done, from embeddings."""
        schema = np.fromiter((si for si, _ in cands), np.int64, len(cands))
        args = np.full((len(cands), 2), -1, np.int64)
        for i, (_, a) in enumerate(cands):
            args[i, : len(a)] = a
        return self.readout_arrays(h, g, schema, args)

    def readout_arrays(
        self, h: np.ndarray, g: AtomGraph, schema: np.ndarray, args: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """:meth:`readout` with the candidates as arrays: ``schema`` (C,) and ``args`` (C, 2)
        (unused argument slots ignored). Each schema's rows go through its head in one
        product, in candidate order."""
        pool = np.maximum(h.max(0), -1.0) if g.n else np.full(self.cfg.hidden, -1.0, np.float32)
        gl = np.concatenate([pool, g.nullary])
        out = np.empty(schema.size, np.float32)
        for si in np.unique(schema).tolist():
            rows = np.flatnonzero(schema == si)
            ar = self.cfg.schemas[si][1]
            x = np.concatenate(
                [*(h[args[rows, j]] for j in range(ar)), np.broadcast_to(gl, (rows.size, gl.size))],
                1,
            )
            out[rows] = self._run(self.heads[si], x)[:, 0]
        return out, float(self._run(self.done, gl[None])[0, 0])

    def logits(
        self, g: AtomGraph, cands: Sequence[tuple[int, tuple[int, ...]]], rounds: int | None = None
    ) -> tuple[np.ndarray, float]:
        """The logits of ``cands`` and of done after the graph's own rounds from zeros."""
        return self.readout(self.embed(g, rounds)[0], g, cands)
