"""The atoms encoder's rounds in C (``atoms_native.c``), full and incremental, by ctypes.

A decision of the learned blocksworld planner runs ``L + 4`` rounds from zero embeddings over
every object; between two decisions only a few atoms change. Since rounds start from zeros,
an object's embedding after round ``t`` depends only on what lies within ``t`` atoms of it, and
it changes only where an input changed: :class:`IncrementalEmbed` keeps every round of an
earlier pass and recomputes, round by round, only the objects whose atoms changed and those at
or next to an object whose embedding came out different (bit for bit) the round before. Every
object's round is one C function with one order of summation, so the incremental pass gives
the full pass's embeddings exactly (``tests/test_atoms_incremental.py`` holds them equal, bit
for bit, in closed loops with failures and disturbances).

The nullary bits (``handempty``) feed every object's update: when they change every object
is a seed and nothing is saved, so a pass is cached per nullary vector (two: a hand-empty
state is compared with the last hand-empty one, a holding state with the last holding one).

The C pass is not numpy's: :class:`~neuroplanner.networks.atoms.NumpyAtomNet` multiplies with
BLAS, whose sums depend on the matrix's shape (the same row comes out a few units in the last
place apart in a 488-row and a 2,000-row product), so no subset of it can be recomputed
exactly. The two agree to ~1e-6 (the same test). Built like the LSTM recurrence
(:mod:`neuroplanner.training.native`: the system compiler, cached per source, flags and CPU);
:func:`available` is false without a compiler or with ``NEUROPLANNER_NATIVE=0``.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from neuroplanner.networks.atoms import AtomConfig, AtomGraph, NumpyAtomNet
from neuroplanner.training import native

SOURCE = Path(__file__).with_name("atoms_native.c")
CACHE_FLOATS = 1 << 25
"""Most floats one cached pass may hold ((rounds + 1) x objects x width: 128 MiB); a pass
larger than this (a single tower of thousands of blocks) runs full, without a cache."""

_P = ctypes.c_void_p


@cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("NEUROPLANNER_NATIVE", "1") == "0":
        return None
    try:
        lib = ctypes.CDLL(str(native._build(os.environ.get("CC") or "cc", native.FLAGS, SOURCE)))
    except (OSError, subprocess.SubprocessError):
        return None
    i = ctypes.c_int
    lib.atoms_embed.argtypes = [i] * 7 + [_P] * 15 + [i, i, i] + [_P] * 6
    lib.atoms_embed.restype = ctypes.c_longlong
    lib.atoms_seeds.argtypes = [i, i, i] + [_P] * 11
    lib.atoms_seeds.restype = None
    return lib


def available() -> bool:
    """True when the C rounds are built and loaded (not disabled by the environment)."""
    return _library() is not None


def supports(cfg: AtomConfig) -> bool:
    """Whether the C rounds run this model: built, and widths multiples of 8 up to 256 (the
    C code's 8-float vectors and buffers)."""
    return available() and all(w % 8 == 0 and 8 <= w <= 256 for w in (cfg.hidden, cfg.msg_hidden))


def _p(a: np.ndarray) -> int:
    assert a.flags.c_contiguous, "atoms native: arrays must be contiguous"
    return int(a.ctypes.data)


@dataclass(frozen=True)
class Atoms:
    """A graph's binary atoms for the C rounds: ``src``, ``dst`` (E) grouped by relation
    (relation r's at ``eoff[r]`` .. ``eoff[r + 1]``); per relation and argument position each
    object's atoms in atom order, ``indptr`` (2 K, n + 1) into ``eid`` (all int32)."""

    src: np.ndarray
    dst: np.ndarray
    eoff: np.ndarray
    indptr: np.ndarray
    eid: np.ndarray

    @classmethod
    def of(cls, g: AtomGraph) -> Atoms:
        n = g.n
        src = np.concatenate([s for s, _ in g.edges] or [np.zeros(0, np.int64)])
        dst = np.concatenate([e for _, e in g.edges] or [np.zeros(0, np.int64)])
        eoff = np.zeros(len(g.edges) + 1, np.int64)
        np.cumsum([s.size for s, _ in g.edges], out=eoff[1:])
        ptrs, eids = [], []
        for r, (s, e) in enumerate(g.edges):
            for own in (s, e):
                order = np.argsort(own, kind="stable")
                ptr = np.zeros(n + 1, np.int64)
                np.cumsum(np.bincount(own, minlength=n), out=ptr[1:])
                ptrs.append(ptr + 2 * eoff[r] + (own is e) * s.size)
                eids.append(order + eoff[r])
        i32 = np.int32
        return cls(
            _c(src, i32), _c(dst, i32), _c(eoff, i32),
            _c(np.stack(ptrs) if ptrs else np.zeros((0, n + 1)), i32),
            _c(np.concatenate(eids) if eids else np.zeros(0), i32),
        )  # fmt: skip


def _c(a: np.ndarray, dtype: type) -> np.ndarray:
    """Contiguous, of ``dtype``, never empty (a C pointer to one unused element)."""
    a = np.ascontiguousarray(a, dtype)
    return a if a.size else np.zeros(1, dtype)


class NativeAtoms:
    """A :class:`NumpyAtomNet`'s weights laid out for the C rounds."""

    def __init__(self, net: NumpyAtomNet) -> None:
        lib = _library()
        if lib is None or not supports(net.cfg):
            raise RuntimeError("the atoms C rounds do not run this model (see supports)")
        self.lib, self.cfg = lib, net.cfg
        c = net.cfg
        self.dims = (c.hidden, c.msg_hidden, len(c.binary), len(c.unary), len(c.nullary))
        f32 = np.float32
        if c.binary:
            self.msg = tuple(_c(np.stack([w[j] for w in net.msg]), f32) for j in range(4))
        else:
            self.msg = tuple(np.zeros(1, f32) for _ in range(4))
        self.upd = tuple(_c(w, f32) for w in net.update)

    def run(
        self,
        g: AtomGraph,
        at: Atoms,
        rounds: int,
        H: np.ndarray,
        valid: int,
        keep: bool,
        seed: np.ndarray,
    ) -> int:
        """``rounds`` rounds into ``H`` (see ``atoms_native.c``); the object-rounds computed."""
        d, mh, k, u, z = self.dims
        n, e = g.n, int(at.eoff[-1]) if k else 0
        unary = _c(g.unary, np.float32)
        nullary = _c(g.nullary, np.float32)
        work = np.empty(4 * n + e + 1, np.int32)
        P = np.empty(n * max(2 * k, 1) * mh + 1, np.float32)
        M = np.empty(e * 2 * d + 1, np.float32)
        tmp = np.empty(n * d + 1, np.float32)
        assert H.flags.c_contiguous and H.dtype == np.float32 and H.shape[1:] == (n, d)
        done = self.lib.atoms_embed(
            n, e, d, mh, k, u, z, *(_p(w) for w in self.msg), *(_p(w) for w in self.upd),
            _p(at.src), _p(at.dst), _p(at.eoff), _p(at.indptr), _p(at.eid), _p(unary),
            _p(nullary), rounds, valid, int(keep), _p(H), _p(seed), _p(work), _p(P), _p(M),
            _p(tmp),
        )  # fmt: skip
        if done < 0:
            raise RuntimeError("atoms native: a width above the C buffers' 256")
        return int(done)

    def embed(self, g: AtomGraph, rounds: int | None = None) -> tuple[np.ndarray, int]:
        """The full pass: (n, d) embeddings after ``rounds`` (default: the graph's own)."""
        t = g.rounds if rounds is None else rounds
        H = np.zeros((2, g.n, self.cfg.hidden), np.float32)
        self.run(g, Atoms.of(g), t, H, 0, False, np.zeros(g.n + 1, np.uint8))
        return H[t & 1].copy(), t


class _Cached:
    """One cached pass: every round's embeddings and the graph they were computed on."""

    def __init__(self, g: AtomGraph, at: Atoms, H: np.ndarray) -> None:
        self.nullary, self.n = g.nullary.tobytes(), g.n
        self.unary, self.atoms, self.H, self.valid = _c(g.unary, np.float32), at, H, 0


class IncrementalEmbed:
    """The full pass's embeddings, recomputing only what changed since a cached pass (one
    cache per nullary vector, the ``keep`` most recently used)."""

    def __init__(self, net: NativeAtoms, keep: int = 2, cache_floats: int = CACHE_FLOATS):
        self.net, self.keep, self.cache_floats = net, keep, cache_floats
        self._caches: list[_Cached] = []
        self.computed = 0
        """Object-rounds computed since :meth:`clear` (against ``full`` for full passes)."""
        self.full = 0

    def clear(self) -> None:
        """Forget every cached pass (a new task)."""
        self._caches = []
        self.computed = self.full = 0

    def embed(self, g: AtomGraph) -> tuple[np.ndarray, int]:
        """(n, d) embeddings after the graph's own rounds, and the rounds."""
        d, t, n = self.net.cfg.hidden, g.rounds, g.n
        self.full += t * n
        if (t + 1) * n * d > self.cache_floats:  # too big to keep: a full pass
            self.computed += t * n
            return self.net.embed(g)
        at = Atoms.of(g)
        key = g.nullary.tobytes()
        c = next((c for c in self._caches if c.nullary == key and c.n == n), None)
        seed = np.ones(n + 1, np.uint8)
        if c is None:
            c = _Cached(g, at, np.zeros((t + 1, n, d), np.float32))
            self._caches = [c, *self._caches][: self.keep]
        else:
            self._caches = [c, *(x for x in self._caches if x is not c)]
            unary, a0 = _c(g.unary, np.float32), c.atoms
            self.net.lib.atoms_seeds(
                n, len(g.edges), g.unary.shape[1], _p(a0.src), _p(a0.dst), _p(a0.indptr),
                _p(a0.eid), _p(c.unary), _p(at.src), _p(at.dst), _p(at.indptr), _p(at.eid),
                _p(unary), _p(seed),
            )  # fmt: skip
            if c.H.shape[0] < t + 1:  # more rounds than cached: the rest run full
                H = np.zeros((t + 1, n, d), np.float32)
                H[: c.valid + 1] = c.H[: c.valid + 1]
                c.H = H
            c.unary, c.atoms = unary, at
        self.computed += self.net.run(g, at, t, c.H, min(c.valid, t), True, seed)
        c.valid = t
        return c.H[t].copy(), t
