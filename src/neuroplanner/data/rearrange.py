"""Rearrangement decisions as arrays: the task spec, the state, the candidate cells, the labels.

The object-centric planner (``networks/relational.py``) sees, per episode, the task spec that
``reset(task)`` hands it once (every cube's goal, the buffer) and, per step, the state (each
cube's cell or *held*). Nothing here is computed from the goal for the network: comparisons
between positions and goals happen inside the model. What this module adds is

- the **candidate cells** a Place can point at: every cube's goal, the buffer, and the 24 cells
  around the buffer (a fixed pattern of offsets, so the planner has free non-goal cells to park
  on when the buffer itself is taken; see :func:`~neuroplanner.world.rearrange.parking_cells`);
- the **labels**: the set of optimal actions of a state (the expert is optimal from any state,
  and every optimal action counts as right), laid out as the network's outputs
  ``[Pick cube 0..N-1, Done, Place candidate 0..M-1]``;
- **states to learn from**: random legal states (hand empty and holding, cubes on goals, the
  buffer taken), expert trajectories with failures, and (in ``training/rearrange.py``) the
  learner's own rollouts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.world.domain import Action, Domain, Pos, Primitive, State, Task
from neuroplanner.world.rearrange import chain_head, optimal_actions

# The 5x5 block around the buffer, nearest first: parking places the planner can always name.
OFFSETS: tuple[tuple[int, int], ...] = tuple(
    sorted(
        ((dx, dy) for dx in range(-2, 3) for dy in range(-2, 3) if (dx, dy) != (0, 0)),
        key=lambda d: (max(abs(d[0]), abs(d[1])), abs(d[0]) + abs(d[1]), d),
    )
)
N_EXTRA = 1 + len(OFFSETS)  # candidates beside the goals: the buffer and its neighbours


def tolerance(domain: Domain) -> float:
    """Two positions are the same place when closer than this in both axes (the domain's
    collision rule: equal cells on the grid, overlapping cubes in the continuous domain)."""
    return domain.cell_width if domain.continuous else 0.5


@dataclass(frozen=True)
class Spec:
    """What the planner keeps from ``reset(task)``: goals, buffer and the candidate cells."""

    goal: np.ndarray  # (N, 2) every cube's goal
    buffer: np.ndarray  # (2,)
    cand: np.ndarray  # (M, 2) with M = N + N_EXTRA: goals, buffer, buffer's neighbours
    cand_valid: np.ndarray  # (M,) bool: on the table
    tol: float

    @property
    def n_cubes(self) -> int:
        return len(self.goal)


def spec_of(domain: Domain, task: Task) -> Spec:
    """The arrays of a task spec; the neighbour cells step by one cell width."""
    goal = np.asarray(task.goal, dtype=np.float64).reshape(-1, 2)
    buffer = np.asarray(task.temp, dtype=np.float64)
    step = domain.cell_width if domain.continuous else 1.0
    near = buffer[None, :] + step * np.asarray(OFFSETS, dtype=np.float64)
    cand = np.concatenate([goal, buffer[None, :], near], 0)
    hi = 1.0 if domain.continuous else domain.grid - 1.0
    valid = np.asarray((cand >= 0.0).all(-1) & (cand <= hi).all(-1), dtype=bool)
    return Spec(goal, buffer, cand, valid, tolerance(domain))


def candidate_cells(goal: np.ndarray, buffer: np.ndarray, grid: int) -> np.ndarray:
    """:func:`spec_of`'s candidates for ``E`` grid episodes at once, as integer cells
    ``x * grid + y`` (the numpy planners' layout): (E, N + N_EXTRA) from ``goal`` (E, N) and
    ``buffer`` (E,), -1 where a neighbour of the buffer is off the table."""
    off = np.asarray(OFFSETS, dtype=np.int64)
    bx, by = buffer // grid, buffer % grid
    nx, ny = bx[:, None] + off[None, :, 0], by[:, None] + off[None, :, 1]
    ok = (nx >= 0) & (nx < grid) & (ny >= 0) & (ny < grid)
    near_ = np.where(ok, nx * grid + ny, -1)
    return np.concatenate([goal, buffer[:, None], near_], 1)


def positions_of(state: State) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) cube positions with NaN for the held cube, and (N,) held flags."""
    pos = np.array(
        [(np.nan, np.nan) if p is None else p for p in state.positions], dtype=np.float64
    ).reshape(-1, 2)
    held = np.zeros(len(state.positions), dtype=np.float64)
    if state.held is not None:
        held[state.held] = 1.0
    return pos, held


def action_of(spec: Spec, index: int) -> Action:
    """The action that output ``index`` of ``[Pick 0..N-1, Done, Place cand 0..M-1]`` means."""
    n = spec.n_cubes
    if index < n:
        return Action(Primitive.PICK, cube=index)
    if index == n:
        return Action(Primitive.DONE)
    x, y = spec.cand[index - n - 1]
    return Action(Primitive.PLACE, target=(float(x), float(y)))


def label_mask(domain: Domain, task: Task, state: State, spec: Spec) -> np.ndarray:
    """The optimal outputs of ``state``: a (N + 1 + M,) bool mask (ties all count as right).

    Same rule as :func:`~neuroplanner.world.rearrange.is_optimal` (a test holds them equal), in
    one pass over the candidates: a held cube whose goal is free goes there; otherwise any free
    cell on the table except the goal of its chain's head.
    """
    n, m = spec.n_cubes, len(spec.cand)
    out = np.zeros(n + 1 + m, dtype=bool)
    if state.held is None:
        for a in optimal_actions(domain, task, state):
            out[n if a.cube is None else a.cube] = True  # Done, or Pick(cube)
        return out
    pos, _ = positions_of(state)
    tol = spec.tol
    occupied = _near(spec.cand[:, None, :], pos[None, :, :], tol).any(-1)  # (M,)
    h = state.held
    goal_h = spec.goal[h]
    if not _near(goal_h[None, :], pos, tol).any():
        out[n + 1 :] = _near(spec.cand, goal_h[None, :], tol) & ~occupied & spec.cand_valid
        return out
    ok = spec.cand_valid & ~occupied
    head = chain_head(domain, task, state, h)
    if head is not None:
        ok &= ~_near(spec.cand, spec.goal[head][None, :], tol)
    out[n + 1 :] = ok
    return out


def _near(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return (np.abs(a - b) < tol).all(-1)


# --- states to learn from --------------------------------------------------------------------
def random_state(domain: Domain, task: Task, rng: np.random.Generator) -> State:
    """A random legal state of ``task``: some cubes on their goals, the rest on random free
    cells (other cubes' goals and the buffer included), the hand empty or holding one cube.

    The mix varies per call (how many on goal, whether a cube sits on the buffer) so that every
    local situation the expert's rule distinguishes occurs often at small N.
    """
    n = task.n_cubes
    held = int(rng.integers(n)) if rng.random() < 0.5 else None
    p_goal = rng.random()
    order = rng.permutation(n)
    cells: dict[int, Pos] = {}
    taken: set[Pos] = set()
    if rng.random() < 0.25 and n > (held is not None):  # someone sits on the buffer
        i = int(rng.choice([c for c in range(n) if c != held]))
        cells[i] = task.temp
        taken.add(task.temp)
    for i in order:
        i = int(i)
        if i == held or i in cells:
            continue
        g = task.goal[i]
        if rng.random() < p_goal and g not in taken:
            cells[i] = g
        else:
            cells[i] = _free_cell(domain, rng, taken)
        taken.add(cells[i])
    positions = tuple(None if i == held else cells[i] for i in range(n))
    return State(positions, held)


def structured_state(domain: Domain, task: Task, rng: np.random.Generator) -> State:
    """A legal state built from chains and cycles: cubes grouped at random, each cycle group
    standing on each other's goals in a ring, each chain group in a line whose head's goal is
    free, the rest on their goals or on random cells; then perhaps one cube in the hand.

    Random placements alone rarely make cycles of three or more with no chain head anywhere
    (the state where every misplaced cube must be parked), so this draws them on purpose.
    """
    n = task.n_cubes
    order = [int(i) for i in rng.permutation(n)]
    cells: dict[int, Pos] = {}
    k = 0
    while k < n:
        size = int(rng.integers(1, n - k + 1))
        group, k = order[k : k + size], k + size
        if size == 1:
            continue  # placed below
        for a, b in zip(group[:-1], group[1:], strict=True):
            cells[a] = task.goal[b]  # a stands on b's goal: b is blocked by a
        if rng.random() < 0.5:
            cells[group[-1]] = task.goal[group[0]]  # close the ring
    taken = set(cells.values())
    for i in order:
        if i in cells:
            continue
        g = task.goal[i]
        cells[i] = g if g not in taken and rng.random() < 0.5 else _free_cell(domain, rng, taken)
        taken.add(cells[i])
    held = int(rng.integers(n)) if rng.random() < 0.5 else None
    return State(tuple(None if i == held else cells[i] for i in range(n)), held)


def cyclic_task(domain: Domain, n_cubes: int, rng: np.random.Generator) -> Task:
    """A random task whose goals are partly other cubes' start cells (a random permutation of a
    random subset), so that chains and cycles of every length occur from the start."""
    from neuroplanner.world.rearrange import random_task

    base = random_task(domain, n_cubes, rng)
    k = int(rng.integers(0, n_cubes + 1))
    movers = [int(i) for i in rng.permutation(n_cubes)[:k]]
    goal = list(base.goal)
    for i, j in zip(movers, np.roll(movers, 1), strict=True):
        goal[i] = base.start[int(j)]
    used = set(goal)
    for i in range(n_cubes):  # a kept goal may now clash with a moved one: draw it again
        if goal.count(goal[i]) > 1 and i not in movers:
            used.discard(goal[i])
            goal[i] = _free_cell(domain, rng, used | set(base.start))
            used.add(goal[i])
    avoid = set(base.start) | set(goal)
    buffer = base.temp if base.temp not in avoid else _free_cell(domain, rng, avoid)
    return Task(base.start, tuple(goal), buffer)


def _free_cell(domain: Domain, rng: np.random.Generator, taken: set[Pos]) -> Pos:
    for _ in range(100_000):
        p = domain.random_pos(rng)
        if p not in taken:
            return p
    raise RuntimeError("no free cell")  # cannot happen: random tasks leave free cells


@dataclass(frozen=True)
class Example:
    """One decision to learn: the task, the state and its optimal-output mask."""

    task: Task
    state: State
    label: np.ndarray


def example(domain: Domain, task: Task, state: State) -> Example:
    return Example(task, state, label_mask(domain, task, state, spec_of(domain, task)))


def collate(domain: Domain, examples: Sequence[Example]) -> dict[str, np.ndarray]:
    """Pad a list of examples (any N) to one batch of float32 arrays plus masks.

    Keys: ``pos`` (B, N, 2, NaN for held or padding), ``held`` (B, N), ``goal`` (B, N, 2),
    ``buffer`` (B, 2), ``cand`` (B, M, 2), ``cube_valid`` (B, N), ``cand_valid`` (B, M),
    ``tol`` (B,), ``label`` (B, N + 1 + M) where N is the largest cube count in the batch.
    """
    n = max(e.task.n_cubes for e in examples)
    specs = [spec_of(domain, e.task) for e in examples]
    states = [e.state for e in examples]
    out = pack(specs, states, n)
    out["label"] = pad_labels([(e.task.n_cubes, e.label) for e in examples], n, N_EXTRA)
    return out


def pack(specs: Sequence[Spec], states: Sequence[State], n: int) -> dict[str, np.ndarray]:
    """Network inputs for a batch of (spec, state) rows padded to ``n`` cubes (float32)."""
    return pad_rows(specs, states, n, N_EXTRA, np.float32)


def pad_rows(
    specs: Sequence[Spec], states: Sequence[State], n: int, extras: int, dtype: type[np.floating]
) -> dict[str, np.ndarray]:
    """The batch layout both domains share: rows padded to ``n`` cubes and ``n + extras``
    candidates (each row's goals first, then its other candidates from index ``n``), so that
    one output index means the same kind of token in every row. Coordinates and ``tol`` in
    ``dtype`` (the grid's float32; the continuous domain's float64, for exact comparisons)."""
    bsz, m = len(specs), n + extras
    pos = np.full((bsz, n, 2), np.nan, dtype=dtype)
    goal = np.full((bsz, n, 2), np.nan, dtype=dtype)
    cand = np.full((bsz, m, 2), np.nan, dtype=dtype)
    held = np.zeros((bsz, n), dtype=np.float32)
    cube_valid = np.zeros((bsz, n), dtype=bool)
    cand_valid = np.zeros((bsz, m), dtype=bool)
    buffer = np.zeros((bsz, 2), dtype=dtype)
    tol = np.zeros(bsz, dtype=dtype)
    for b, (s, st) in enumerate(zip(specs, states, strict=True)):
        k = s.n_cubes
        p, h = positions_of(st)
        pos[b, :k], held[b, :k], goal[b, :k] = p, h, s.goal
        cube_valid[b, :k] = True
        e = len(s.cand) - k
        cand[b, :k], cand[b, n : n + e] = s.cand[:k], s.cand[k:]
        cand_valid[b, :k], cand_valid[b, n : n + e] = s.cand_valid[:k], s.cand_valid[k:]
        buffer[b], tol[b] = s.buffer, s.tol
    return {
        "pos": pos,
        "held": held,
        "goal": goal,
        "buffer": buffer,
        "cand": cand,
        "cube_valid": cube_valid,
        "cand_valid": cand_valid,
        "tol": tol,
    }


def pad_labels(rows: Sequence[tuple[int, np.ndarray]], n: int, extras: int) -> np.ndarray:
    """(B, 2 n + 1 + extras) label masks in :func:`pad_rows`'s layout from ``(cubes, mask)``
    rows in each row's own layout ``[Pick 0..k-1, Done, goals 0..k-1, other candidates]``
    (the inverse of :func:`output_index`)."""
    label = np.zeros((len(rows), 2 * n + 1 + extras), dtype=bool)
    for b, (k, lab) in enumerate(rows):
        label[b, :k] = lab[:k]
        label[b, n] = lab[k]
        label[b, n + 1 : n + 1 + k] = lab[k + 1 : 2 * k + 1]
        label[b, 2 * n + 1 : 2 * n + 1 + len(lab) - (2 * k + 1)] = lab[2 * k + 1 :]
    return label


def output_index(n_padded: int, n_cubes: int, index: int) -> int:
    """Map an output index of a batch padded to ``n_padded`` cubes back to the row's own
    layout ``[Pick 0..n_cubes-1, Done, goals 0..n_cubes-1, buffer, neighbours]``."""
    if index < n_padded:
        return index
    if index == n_padded:
        return n_cubes
    c = index - n_padded - 1  # candidate number in the padded layout
    if c < n_padded:
        return n_cubes + 1 + c
    return 2 * n_cubes + 1 + (c - n_padded)


# --- the fixed-input baseline's encoding -----------------------------------------------------
def flat_rows(
    specs: Sequence[Spec], states: Sequence[State], n_cubes: int, grid: int
) -> np.ndarray:
    """(B, F) one-hot rows for :class:`~neuroplanner.networks.flat.FlatNet`: per cube its cell's
    x and y (slot ``grid`` = held), the hand bit, then every goal's and the buffer's x and y."""
    g = grid
    out = np.zeros((len(specs), n_cubes * 2 * (g + 1) + 1 + n_cubes * 2 * g + 2 * g), np.float32)
    for b, (s, st) in enumerate(zip(specs, states, strict=True)):
        if s.n_cubes != n_cubes:
            raise ValueError(f"the flat encoding takes exactly {n_cubes} cubes")
        for i, p in enumerate(st.positions):
            x, y = (g, g) if p is None else (int(p[0]), int(p[1]))
            out[b, i * 2 * (g + 1) + x] = 1.0
            out[b, i * 2 * (g + 1) + g + 1 + y] = 1.0
        k = n_cubes * 2 * (g + 1)
        out[b, k] = float(st.held is None)
        k += 1
        for i, (x, y) in enumerate(s.goal.astype(int)):
            out[b, k + i * 2 * g + x] = 1.0
            out[b, k + i * 2 * g + g + y] = 1.0
        k += n_cubes * 2 * g
        bx, by = s.buffer.astype(int)
        out[b, k + bx] = 1.0
        out[b, k + g + by] = 1.0
    return out


def advance(
    domain: Domain, state: State, action: Action, p: float, rng: np.random.Generator
) -> State | None:
    """The world's answer to ``action``: a failure with probability ``p`` (a failed pick changes
    nothing, a failed place drops the cube on a random free cell), None if inapplicable.

    The same rules as :meth:`Domain.apply` / :meth:`Domain.apply_failed` (and the same draws:
    the failure, then the drop cell), with the failure draw in the same place, and without
    building the named preconditions at every step of a 128-cube episode.
    """
    if action.kind is Primitive.DONE:
        return state
    pos = list(state.positions)
    if action.kind is Primitive.PICK:
        c = action.cube
        if state.held is not None or c is None or not 0 <= c < len(pos) or pos[c] is None:
            return None
        if p > 0.0 and rng.random() < p:
            return state
        pos[c] = None
        return State(tuple(pos), c)
    t = action.target
    if state.held is None or t is None or not domain.in_bounds(t) or not domain.is_free(state, t):
        return None
    if p > 0.0 and rng.random() < p:
        t = domain.random_free(rng, state, avoid=[t])
    pos[state.held] = t
    return State(tuple(pos), None)
