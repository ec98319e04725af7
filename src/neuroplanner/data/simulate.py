"""The expert and the failure model, vectorised over episodes: the fast swap generator.

:func:`simulate_swap` runs ``n`` swap episodes at once with numpy, one vector step per timestep.
It is a *copy*, not a definition: the expert's decisions are those of
:class:`neuroplanner.world.expert.Expert`, the failures those of
:class:`neuroplanner.world.domain.FailureModel` with a plain probability ``p`` (a failed pick
changes nothing; a failed place drops the cube on a uniformly random free cell other than its
target, :meth:`neuroplanner.world.domain.Domain.apply_failed`). The replay test in
``tests/test_data.py`` holds every generated episode equal to those scalar definitions; a change
of semantics goes there first, then here.
"""

from __future__ import annotations

import numpy as np

from neuroplanner.data.encoding import NULL, Encoding
from neuroplanner.world.domain import Domain


def _sample_positions(domain: Domain, rng: np.random.Generator, n: int) -> np.ndarray:
    if domain.continuous:
        return rng.random((n, 2), dtype=np.float32)
    return rng.integers(0, domain.grid, size=(n, 2)).astype(np.float32)


def _collide(domain: Domain, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if domain.continuous:
        return (np.abs(a - b) < domain.cell_width).all(-1)
    return (a == b).all(-1)


def _sample_clear(domain: Domain, rng: np.random.Generator, avoid: list[np.ndarray]) -> np.ndarray:
    """For each row, a random position colliding with none of the rows of ``avoid``."""
    n = len(avoid[0]) if avoid else 0
    out = _sample_positions(domain, rng, n)
    bad = np.zeros(n, dtype=bool)
    for a in avoid:
        bad |= _collide(domain, out, a)
    while bad.any():
        idx = np.flatnonzero(bad)
        out[idx] = _sample_positions(domain, rng, len(idx))
        bad[:] = False
        for a in avoid:
            bad[idx] = bad[idx] | _collide(domain, out[idx], a[idx])
    return out


def padded(n: int, maxlen: int, enc: Encoding) -> dict[str, np.ndarray]:
    """Empty episode arrays: null observations, -1 actions, nothing unmasked."""
    return {
        "obs": np.full((n, maxlen, enc.n_obs), NULL, dtype=np.float32),
        "action": np.full((n, maxlen), -1, dtype=np.int8),
        "args": np.full((n, maxlen, 2), NULL, dtype=np.float32),
        "mask": np.zeros((n, maxlen), dtype=bool),
        "failed": np.zeros((n, maxlen), dtype=bool),
        "move": np.full((n, maxlen), -1, dtype=np.int8),
    }


def simulate_swap(
    domain: Domain, n: int, p: float, maxlen: int, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """``n`` swap episodes of the expert under Bernoulli(p) failures, ``maxlen`` steps at most."""
    enc = Encoding(domain)
    a0 = _sample_positions(domain, rng, n)
    b0 = _sample_clear(domain, rng, [a0])
    temp = _sample_clear(domain, rng, [a0, b0])
    pos = np.stack([a0, b0], 1)  # (n, 2 cubes, 2)
    mcube = np.array([0, 1, 0])
    mtarget = np.stack([temp, a0, b0], 1)  # (n, 3 moves, 2)
    held = np.full(n, -1, dtype=np.int64)
    k = np.zeros(n, dtype=np.int64)
    live = np.ones(n, dtype=bool)
    rows = np.arange(n)
    out = padded(n, maxlen, enc)
    hm = enc.held_marker()
    for t in range(maxlen):
        obs = out["obs"][:, t]
        for c in range(2):
            obs[:, 2 * c : 2 * c + 2] = np.where((held == c)[:, None], hm, pos[:, c])
        obs[:, 4] = held >= 0
        if t == 0:
            obs[:, 5:7] = temp
        kc = np.minimum(k, 2)
        target = mtarget[rows, kc]
        holding = held >= 0
        act = np.where(holding, enc.place_class, np.where(k >= 3, enc.done_class, mcube[kc]))
        fail = (rng.random(n) < p) & live & (act != enc.done_class)
        out["action"][:, t] = np.where(live, act, -1)
        out["move"][:, t] = np.where(live, k, -1)
        out["mask"][:, t] = live
        out["failed"][:, t] = fail
        is_place = live & holding
        out["args"][:, t] = np.where(is_place[:, None], target, NULL)
        ok_pick = live & ~holding & (k < 3) & ~fail
        ok_place = is_place & ~fail
        bad_place = is_place & fail
        held_c = np.maximum(held, 0)
        if bad_place.any():
            idx = np.flatnonzero(bad_place)
            other = pos[idx, 1 - held_c[idx]]
            pos[idx, held_c[idx]] = _sample_clear(domain, rng, [target[idx], other])
        pos[ok_place, held_c[ok_place]] = target[ok_place]
        k = k + ok_place
        held = np.where(ok_pick, mcube[kc], np.where(is_place, -1, held))
        live = live & (act != enc.done_class)
    out["length"] = out["mask"].sum(1).astype(np.int16)
    out["finished"] = ~live
    return out
