"""Continuous-domain rearrangement decisions as arrays: spec, candidate points, labels, states.

The continuous domain ([0,1]^2, two cubes collide when closer than a cell width ``w`` in both
axes, a cube is on its goal within ``TOLERANCE * w`` Chebyshev) needs two relations where the
grid has one "same cell" test: *collides with* (blocks) and *within tolerance of* (on goal).
Both are computed inside the planner (``networks/relational_continuous.py``) from raw
positions and the spec kept from ``reset``; this module only lays the arrays out.

- **Candidate points** a Place may point at: every goal, the buffer, the 24 points of the
  5x5 block around it at one cell width (the grid's ``OFFSETS``) and the half-cell lattice
  of parking points (the expert's), rounded to float32 as the environment stores every
  position, so that the planner's collision test and the environment's see the same numbers.
  (The buffer's block alone is not enough: at N = 16 a failed drop can leave every one of
  those 25 points blocked while the held cube's goal is taken.)
- **Labels**: the set of optimal outputs by :func:`~neuroplanner.world.rearrange.is_optimal`'s
  continuous rule (a test holds them equal), vectorized over the candidates.
- **States to learn from**: random legal states that put cubes on, near and across goals (so
  that a cube may be within tolerance of its goal yet block a neighbour's, block two goals, or
  sit on the buffer), chains and cycles on purpose, and tasks with goals packed close together.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.data.rearrange import OFFSETS, Spec, pad_labels, pad_rows, positions_of
from neuroplanner.world.domain import Domain, Pos, State, Task
from neuroplanner.world.rearrange import TOLERANCE, optimal_actions, random_task


def lattice(domain: Domain) -> np.ndarray:
    """The half-cell lattice of [0,1]^2 (float32 values, as the expert's parking points):
    (4 G^2, 2) points, the parking candidates beyond the buffer's block."""
    k = 2 * domain.grid
    axis = ((np.arange(k) + 0.5) / k).astype(np.float32).astype(np.float64)
    return np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)


def cspec_of(domain: Domain, task: Task, extra: np.ndarray | None = None) -> Spec:
    """The spec arrays of a continuous task. Candidates: goals, the buffer, its 24 neighbour
    points at one cell width (float32-rounded), then ``extra`` parking points — by default the
    whole half-cell :func:`lattice` (training draws a few of its points per decision instead).
    A candidate is valid when on the table. ``tol`` is the cell width (the collision distance);
    the on-goal tolerance is ``TOLERANCE * tol``."""
    w = domain.cell_width
    goal = np.asarray(task.goal, dtype=np.float64).reshape(-1, 2)
    buffer = np.asarray(task.temp, dtype=np.float64)
    near = buffer[None, :] + w * np.asarray(OFFSETS, dtype=np.float64)
    near = near.astype(np.float32).astype(np.float64)
    more = lattice(domain) if extra is None else np.asarray(extra, np.float64).reshape(-1, 2)
    cand = np.concatenate([goal, buffer[None, :], near, more], 0)
    valid = np.asarray((cand >= 0.0).all(-1) & (cand <= 1.0).all(-1), dtype=bool)
    return Spec(goal, buffer, cand, valid, w)


def collide(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """The domain's collision test, broadcast (NaN, a held cube, collides with nothing)."""
    with np.errstate(invalid="ignore"):
        return (np.abs(a - b) < w).all(-1)


def within(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """On-goal test, broadcast: within ``TOLERANCE * w`` in both axes (as ``at_goal``)."""
    with np.errstate(invalid="ignore"):
        return (np.abs(a - b) <= TOLERANCE * w).all(-1)


def clabel_mask(domain: Domain, task: Task, state: State, spec: Spec) -> np.ndarray:
    """The optimal outputs ``[Pick 0..N-1, Done, Place cand 0..M-1]`` of a continuous state.

    Hand empty: :func:`optimal_actions`. Holding ``h``: its goal free (no cube collides with it)
    means a free candidate within tolerance of it; otherwise any free candidate that blocks no
    goal, or blocks only goals whose cubes are on them (the rule of ``is_optimal``).
    """
    n, m = spec.n_cubes, len(spec.cand)
    out = np.zeros(n + 1 + m, dtype=bool)
    if state.held is None:
        for a in optimal_actions(domain, task, state):
            out[n if a.cube is None else a.cube] = True
        return out
    w = spec.tol
    pos, _ = positions_of(state)
    h = state.held
    free = spec.cand_valid & ~collide(spec.cand[:, None], pos[None], w).any(-1)
    if not collide(spec.goal[h][None], pos, w).any():
        out[n + 1 :] = free & within(spec.cand, spec.goal[h][None], w)
        return out
    placed = within(pos, spec.goal, w)  # (N,) held: False
    blocks = collide(spec.cand[:, None], spec.goal[None], w)  # (M, N)
    only_placed = (blocks & ~placed[None]).sum(-1) == 0
    out[n + 1 :] = free & only_placed
    return out


# --- tasks and states to learn from ----------------------------------------------------------
def _clip(p: np.ndarray) -> Pos:
    x, y = np.clip(p, 0.0, 1.0).astype(np.float32)
    return (float(x), float(y))


def _clear(domain: Domain, p: Pos, others: Sequence[Pos]) -> bool:
    return not any(domain.collide(p, q) for q in others)


def tight_task(domain: Domain, n_cubes: int, rng: np.random.Generator) -> Task:
    """A random legal task whose goals are partly other cubes' starts (chains and cycles from
    the start) and partly packed next to other goals (between 1 and 1.3 cell widths away), so
    that a cube within tolerance of its goal can block a neighbour's."""
    w = domain.cell_width
    base = random_task(domain, n_cubes, rng)
    goals: list[Pos] = []
    for _goal in range(n_cubes):
        for _ in range(50):
            r = rng.random()
            if r < 0.35 and n_cubes > 1:
                p = base.start[int(rng.integers(n_cubes))]
            elif r < 0.7 and goals:
                g = np.asarray(goals[int(rng.integers(len(goals)))])
                off = rng.uniform(-w, w, 2)
                ax = int(rng.integers(2))
                off[ax] = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 1.3) * w
                p = _clip(g + off)
            else:
                p = domain.random_pos(rng)
            if _clear(domain, p, [*goals, base.temp]):
                break
        else:
            p = domain.random_free(rng, State((), None), avoid=[*goals, base.temp])
        goals.append(p)
    return Task(base.start, tuple(goals), base.temp)


def train_task(domain: Domain, n_cubes: int, rng: np.random.Generator) -> Task:
    """Half uniform random tasks, half :func:`tight_task`."""
    return (
        random_task(domain, n_cubes, rng)
        if rng.random() < 0.5
        else tight_task(domain, n_cubes, rng)
    )


def random_cstate(domain: Domain, task: Task, rng: np.random.Generator) -> State:
    """A random legal state of a continuous task: each cube (in random order) on its goal
    (exactly or within tolerance), overlapping its own goal, across another cube's goal, on or
    next to the buffer, or at a random point — whichever keeps clear of the cubes placed so far;
    with probability 1/2 a chain or cycle is laid first; the hand empty or holding one cube."""
    n, w = task.n_cubes, domain.cell_width
    held = int(rng.integers(n)) if rng.random() < 0.5 else None
    weights = rng.dirichlet(np.ones(5))  # the mix of modes varies per state
    pos: dict[int, Pos] = {}
    order = [int(i) for i in rng.permutation(n)]
    if rng.random() < 0.5 and n > 1:  # a chain or a ring: a stands across b's goal
        k = int(rng.integers(2, n + 1))
        group = order[:k]
        pairs = list(zip(group[:-1], group[1:], strict=True))
        if rng.random() < 0.5:
            pairs.append((group[-1], group[0]))
        for a, b in pairs:
            if a == held:
                continue
            p = _clip(np.asarray(task.goal[b]) + _jitter(rng, w))
            if _clear(domain, p, list(pos.values())):
                pos[a] = p
    for i in order:
        if i == held or i in pos:
            continue
        for _ in range(20):
            p = _mode_pos(domain, task, i, int(rng.choice(5, p=weights)), rng)
            if _clear(domain, p, list(pos.values())):
                break
        else:
            p = domain.random_free(rng, State(tuple(pos.values()), None), avoid=[])
        pos[i] = p
    return State(tuple(None if i == held else pos[i] for i in range(n)), held)


def _jitter(rng: np.random.Generator, w: float) -> np.ndarray:
    """No offset a third of the time, else uniform within one cell width."""
    return np.zeros(2) if rng.random() < 1 / 3 else rng.uniform(-w, w, 2)


def _mode_pos(domain: Domain, task: Task, i: int, mode: int, rng: np.random.Generator) -> Pos:
    w, tol = domain.cell_width, TOLERANCE * domain.cell_width
    g = np.asarray(task.goal[i])
    if mode == 0:  # on its goal, exactly or within tolerance
        return _clip(g if rng.random() < 0.5 else g + rng.uniform(-tol, tol, 2))
    if mode == 1:  # overlapping its own goal but off it
        off = rng.uniform(-w, w, 2)
        ax = int(rng.integers(2))
        off[ax] = rng.choice([-1.0, 1.0]) * rng.uniform(tol, w)
        return _clip(g + off)
    if mode == 2:  # across another cube's goal
        j = int(rng.integers(task.n_cubes))
        return _clip(np.asarray(task.goal[j]) + _jitter(rng, w))
    if mode == 3:  # on or next to the buffer
        return _clip(np.asarray(task.temp) + _jitter(rng, 1.5 * w))
    return domain.random_pos(rng)


K_TRAIN = 16  # lattice points per training decision (the planner scores the whole lattice)


@dataclass(frozen=True)
class CExample:
    """One continuous decision to learn: task, state, its spec (with the drawn lattice
    points) and the optimal-output mask over ``[Pick, Done, Place spec.cand]``."""

    task: Task
    state: State
    spec: Spec
    label: np.ndarray


def cexample(domain: Domain, task: Task, state: State, rng: np.random.Generator) -> CExample:
    """A labelled decision whose parking candidates beyond the buffer's block are
    :data:`K_TRAIN` lattice points drawn at random."""
    pts = lattice(domain)
    spec = cspec_of(domain, task, pts[rng.choice(len(pts), K_TRAIN, replace=False)])
    return CExample(task, state, spec, clabel_mask(domain, task, state, spec))


def cpack(specs: Sequence[Spec], states: Sequence[State], n: int) -> dict[str, np.ndarray]:
    """Network inputs for a batch of continuous (spec, state) rows padded to ``n`` cubes.
    Coordinates stay float64 so that the model's comparisons are the environment's exactly."""
    extras = max(len(s.cand) - s.n_cubes for s in specs)  # buffer, neighbours, lattice
    return pad_rows(specs, states, n, extras, np.float64)


def ccollate(examples: Sequence[CExample]) -> dict[str, np.ndarray]:
    """Pad continuous examples (any N) to one batch: :func:`cpack` plus ``label``."""
    n = max(e.task.n_cubes for e in examples)
    out = cpack([e.spec for e in examples], [e.state for e in examples], n)
    extras = out["cand"].shape[1] - n
    out["label"] = pad_labels([(e.task.n_cubes, e.label) for e in examples], n, extras)
    return out
