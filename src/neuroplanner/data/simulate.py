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

from neuroplanner.world.domain import Domain
from neuroplanner.world.encoding import NULL, Encoding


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
    """``n`` swap episodes of the expert under Bernoulli(p) failures, ``maxlen`` steps at most.

    Each step works on the episodes still running only (about a third of ``n x maxlen`` on
    the §4.2.5 setup); the random stream is the one every step of every episode drew before
    (one uniform per episode and step, then the re-drops in row order), so the same seed
    gives the same bytes.
    """
    enc = Encoding(domain)
    a0 = _sample_positions(domain, rng, n)
    b0 = _sample_clear(domain, rng, [a0])
    temp = _sample_clear(domain, rng, [a0, b0])
    pos = np.stack([a0, b0], 1)  # (n, 2 cubes, 2)
    mcube = np.array([0, 1, 0])
    mtarget = np.stack([temp, a0, b0], 1)  # (n, 3 moves, 2)
    held = np.full(n, -1, dtype=np.int64)
    k = np.zeros(n, dtype=np.int64)
    live = np.arange(n)  # the running episodes, in row order
    out = padded(n, maxlen, enc)
    out["obs"][:, 0, 5:7] = temp
    for t in range(maxlen):
        draws = rng.random(n)
        if len(live) == 0:
            continue
        live = _step(out, t, live, draws < p, pos, held, k, mcube, mtarget, enc, domain, rng)
    finished = np.ones(n, dtype=bool)
    finished[live] = False
    _fill_ended(out, pos, held, enc)
    out["length"] = out["mask"].sum(1).astype(np.int16)
    out["finished"] = finished
    return out


def _observe(pos: np.ndarray, held: np.ndarray, enc: Encoding) -> np.ndarray:
    """The first five observation entries (both cubes, held flag) of rows ``pos``/``held``."""
    obs = np.empty((len(held), 5), dtype=np.float32)
    for c in range(2):
        obs[:, 2 * c : 2 * c + 2] = np.where((held == c)[:, None], enc.held_marker(), pos[:, c])
    obs[:, 4] = held >= 0
    return obs


def _step(
    out: dict[str, np.ndarray],
    t: int,
    live: np.ndarray,
    fails: np.ndarray,
    pos: np.ndarray,
    held: np.ndarray,
    k: np.ndarray,
    mcube: np.ndarray,
    mtarget: np.ndarray,
    enc: Encoding,
    domain: Domain,
    rng: np.random.Generator,
) -> np.ndarray:
    """Step ``t`` of the running episodes ``live``: record it, apply it; the rows still running."""
    h, kl = held[live], k[live]
    out["obs"][live, t, :5] = _observe(pos[live], h, enc)
    kc = np.minimum(kl, 2)
    target = mtarget[live, kc]
    holding = h >= 0
    act = np.where(holding, enc.place_class, np.where(kl >= 3, enc.done_class, mcube[kc]))
    fail = fails[live] & (act != enc.done_class)
    out["action"][live, t] = act
    out["move"][live, t] = kl
    out["mask"][live, t] = True
    out["failed"][live, t] = fail
    out["args"][live[holding], t] = target[holding]
    held_c = np.maximum(h, 0)
    bad = holding & fail  # a failed place drops the cube on a random clear cell
    if bad.any():
        rows = live[bad]
        other = pos[rows, 1 - held_c[bad]]
        pos[rows, held_c[bad]] = _sample_clear(domain, rng, [target[bad], other])
    placed = holding & ~fail
    pos[live[placed], held_c[placed]] = target[placed]
    k[live] = kl + placed
    picked = ~holding & (kl < 3) & ~fail
    held[live] = np.where(picked, mcube[kc], np.where(holding, -1, h))
    return live[act != enc.done_class]


def _fill_ended(
    out: dict[str, np.ndarray], pos: np.ndarray, held: np.ndarray, enc: Encoding
) -> None:
    """The steps after an episode's end show its final table, as every step of it did."""
    ended = ~out["mask"]
    ended[:, 0] = False  # every episode runs its first step
    final = _observe(pos, held, enc)
    np.copyto(out["obs"][:, :, :5], final[:, None], where=ended[:, :, None])
