"""Tabletop rearrangement: N cubes, any goal arrangement, one buffer cell (no torch).

A rearrangement task is a plain :class:`~neuroplanner.world.domain.Task` whose ``temp`` is the
buffer: free at start and at goal. The thesis's swap is the case N = 2 with goals swapped.

The expert here is *optimal from any state*, not only from the states its own plan visits.
Its reasoning, for the discrete grid (each cell holds one cube, goals are distinct):

- Every misplaced cube ``i`` whose goal cell holds cube ``b(i)`` points at ``b(i)``. A cell is
  the goal of at most one cube, so each cube is pointed at by at most one other: the misplaced
  cubes form disjoint *chains* ending in a *head* (a cube whose goal is free) and *cycles*.
- A chain costs one move per cube (head first); a cycle costs one move more (one member is
  parked). So from a hand-empty state the optimum is ``2 * (misplaced + cycles)`` primitives
  before ``Done``; every pick of a chain head or of a cycle member keeps it, and no other does.
- Holding ``h``: its goal free means place it there. Otherwise it must be parked: any free cell
  is optimal except the goal of the head of ``h``'s own chain (that would close a cycle).
  The buffer is never a goal, so it is always a safe parking cell.

The continuous domain ([0,1]^2, two cubes collide when closer than a cell width ``w`` in both
axes) uses the same rules with two changes. A cube is *on its goal* within :data:`TOLERANCE`
cell widths (Chebyshev distance), and a goal is *blocked* by every cube that collides with it,
so one goal may be blocked by two cubes and one cube may block two goals. The expert places on
the exact goal point, parks on points that block no goal, and when no goal is free it picks a
cube that blocks one (a cycle member first). Its plans there are not proved optimal;
:func:`optimal_cost` is then the length of its failure-free plan.

:func:`optimal_actions` lists every optimal action (metrics count any of them as right);
:func:`expert_action` picks one deterministically; :func:`optimal_cost` is the number of
primitives an optimal plan needs without failures, ``Done`` excluded.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from numbers import Real

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, Pos, State, Task, pick, place

TOLERANCE = 0.25  # continuous domain: on its goal within a quarter cell width (Chebyshev)


def step_budget(n_cubes: int) -> int:
    """The step budget of a rearrangement episode, ``20 N + 100`` (issue 10): room for the
    ~2 N primitives of a plan, many times over under failures, yet bounded for a stuck planner."""
    return 20 * n_cubes + 100


# --- tasks and states ------------------------------------------------------------------------
def random_task(domain: Domain, n_cubes: int, rng: np.random.Generator) -> Task:
    """Uniform random start and goal arrangements of ``n_cubes`` plus a buffer free in both.

    Goals are drawn independently of starts, so chains and cycles of every length occur; the
    buffer is drawn first and every start and goal keeps clear of it (uniform over legal tasks
    on the grid, even when starts and goals together cover every other cell).
    """
    if n_cubes < 1:
        raise NeuroplannerError(f"a rearrangement needs at least one cube, got {n_cubes}")
    if not domain.continuous and n_cubes > domain.grid**2 - 1:
        raise NeuroplannerError(
            f"{n_cubes} cubes do not fit a {domain.grid}x{domain.grid} grid with a free buffer: "
            f"use at most {domain.grid**2 - 1}"
        )
    buffer = domain.random_pos(rng)  # first, so that dense grids always leave it free
    start = _clear_positions(domain, rng, n_cubes, buffer)
    goal = _clear_positions(domain, rng, n_cubes, buffer)
    return Task(start=tuple(start), goal=tuple(goal), temp=buffer)


def random_state(
    domain: Domain, n_cubes: int, rng: np.random.Generator, p_held: float = 0.5
) -> State:
    """A uniformly random legal state: cubes on mutually clear positions (the buffer and other
    cubes' goals included), one of them held with probability ``p_held``."""
    pos: list[Pos | None] = list(_clear_positions(domain, rng, n_cubes))
    held = None
    if rng.random() < p_held:
        held = int(rng.integers(n_cubes))
        pos[held] = None
    return State(tuple(pos), held)


def _clear_positions(
    domain: Domain, rng: np.random.Generator, n: int, avoid: Pos | None = None
) -> list[Pos]:
    """``n`` mutually clear positions, all clear of ``avoid``, uniformly at random."""
    if not domain.continuous:  # sample cells without replacement: exact and fast at any density
        g = domain.grid
        cells = np.arange(g * g)
        if avoid is not None:
            cells = np.delete(cells, int(avoid[0]) * g + int(avoid[1]))
        picked = rng.choice(cells, size=n, replace=False)
        return [(float(c // g), float(c % g)) for c in picked]
    out: list[Pos] = []
    empty = State((), None)
    for _ in range(n):
        out.append(domain.random_free(rng, empty, avoid=[*out, *([avoid] if avoid else [])]))
    return out


def check_task(domain: Domain, task: Task, n_cubes: int | None = None) -> None:
    """Raise :class:`NeuroplannerError` unless ``task`` is a legal rearrangement task (of
    ``n_cubes`` cubes if given): every position a pair of finite numbers on the table, starts
    mutually clear, goals mutually clear, the buffer free at start and at goal."""
    if not isinstance(task, Task):
        raise NeuroplannerError(f"a task is a neuroplanner Task, got {type(task).__name__}")
    try:
        key: tuple[Domain, Task] | None = (domain, task)
        if key in _TASKS_OK and n_cubes in (None, task.n_cubes):
            return  # checked before: a batched harness asks about the same tasks every step
    except TypeError:  # a field that is not hashable (a list): check it every time
        key = None
    _check_task(domain, task, n_cubes)
    if key is not None:
        if len(_TASKS_OK) >= 100_000:
            _TASKS_OK.clear()
        _TASKS_OK.add(key)


_TASKS_OK: set[tuple[Domain, Task]] = set()


def _check_task(domain: Domain, task: Task, n_cubes: int | None) -> None:
    if not isinstance(task.start, tuple | list) or not isinstance(task.goal, tuple | list):
        raise NeuroplannerError("a task's start and goal are sequences of (x, y) positions")
    n = len(task.start)
    if n < 1 or len(task.goal) != n:
        raise NeuroplannerError(
            f"a task needs one goal per cube: {n} cubes, {len(task.goal)} goals"
        )
    if n_cubes is not None and n != n_cubes:
        raise NeuroplannerError(f"the task has {n} cubes, this world {n_cubes}")
    for name, group in (("start", task.start), ("goal", task.goal)):
        seen: set[tuple[float, float]] = set()
        for i, p in enumerate(group):
            q = position(domain, p, f"{name} position of cube {i}")
            if (
                (q in seen)
                if not domain.continuous
                else any(domain.collide(q, r) for r in group[:i])
            ):
                raise NeuroplannerError(f"two cubes share the {name} position {p}")
            seen.add(q)
    t = position(domain, task.temp, "the buffer")
    if any(domain.collide(t, q) for q in (*task.start, *task.goal)):
        raise NeuroplannerError(f"the buffer {task.temp} must be free at start and at goal")


def position(domain: Domain, p: object, what: str) -> Pos:
    """``p`` as a position on the table: two finite real numbers (not bools, not strings), on
    the grid or in [0, 1]^2; anything else raises one :class:`NeuroplannerError` line."""
    ok = (
        isinstance(p, Sequence | np.ndarray)
        and not isinstance(p, str | bytes)
        and len(p) == 2
        and all(isinstance(v, Real) and not isinstance(v, bool | np.bool_) for v in p)
    )
    if not ok:
        raise NeuroplannerError(f"{what} must be a pair of numbers (x, y), got {p!r}")
    x, y = float(p[0]), float(p[1])  # type: ignore[index]
    if not (math.isfinite(x) and math.isfinite(y)):
        raise NeuroplannerError(f"{what} must be finite, got {p!r}")
    if not domain.in_bounds((x, y)):
        g = domain.grid
        table = "on the table [0, 1]^2" if domain.continuous else f"a cell of the {g}x{g} grid"
        raise NeuroplannerError(f"{what} {p!r} is not {table}")
    return (x, y)


def _plain_grid_ok(g: int, n: int, positions: object, held: object) -> bool:
    """A fast yes for :func:`check_state` on the grid (False: ask the full check, which names
    the rule): ``n`` tuples of two int or float cells, distinct, ``None`` only for ``held``."""
    if type(positions) is not tuple or len(positions) != n:
        return False
    if held is not None and (type(held) is not int or not 0 <= held < n):
        return False
    axis = _AXES.get(g) or _AXES.setdefault(g, frozenset(range(g)))
    seen = set()
    for i, p in enumerate(positions):
        if p is None:
            if i != held:
                return False
            continue
        if i == held or type(p) is not tuple or len(p) != 2:
            return False
        x, y = p
        if type(x) not in _PLAIN or type(y) not in _PLAIN or x not in axis or y not in axis:
            return False
        seen.add((x, y))
    return len(seen) == n - (held is not None)


_PLAIN = (float, int)
_AXES: dict[int, frozenset[int]] = {}


def check_state(domain: Domain, task: Task, state: State) -> None:
    """Raise :class:`NeuroplannerError` unless ``state`` is a legal state of ``task``: one
    position per cube, on the table and mutually clear, ``None`` exactly for the held cube."""
    n = task.n_cubes
    if not domain.continuous and _plain_grid_ok(domain.grid, n, state.positions, state.held):
        return  # the common case, in a few comparisons per cube (a batched harness's hot path)
    if not isinstance(state.positions, tuple | list):
        raise NeuroplannerError("a state's positions are a sequence of (x, y) or None")
    if len(state.positions) != n:
        raise NeuroplannerError(f"the state has {len(state.positions)} cubes, the task {n}")
    h = state.held
    if h is not None and (
        isinstance(h, bool | np.bool_) or not isinstance(h, int | np.integer) or not 0 <= h < n
    ):
        raise NeuroplannerError(f"held cube {h!r} does not exist: use 0..{n - 1} or None")
    seen: set[tuple[float, float]] = set()
    for i, p in enumerate(state.positions):
        if (p is None) != (i == h):
            raise NeuroplannerError(f"cube {i} must have no position exactly when held")
        if p is None:
            continue
        q = position(domain, p, f"cube {i}")
        if (
            (q in seen)
            if not domain.continuous
            else any(r is not None and domain.collide(q, r) for r in state.positions[:i])
        ):
            raise NeuroplannerError(f"cube {i} at {p} collides with another cube")
        seen.add(q)


def at_goal(domain: Domain, task: Task, state: State, cube: int) -> bool:
    """Whether ``cube`` is on the table on its goal (within :data:`TOLERANCE` if continuous)."""
    p = state.positions[cube]
    if p is None:
        return False
    g = task.goal[cube]
    if domain.continuous:
        tol = TOLERANCE * domain.cell_width
        return abs(p[0] - g[0]) <= tol and abs(p[1] - g[1]) <= tol
    return p[0] == g[0] and p[1] == g[1]


def solved(domain: Domain, task: Task, state: State) -> bool:
    """Hand empty and every cube on its goal: the success test of a rearrangement episode."""
    return state.hand_empty and all(at_goal(domain, task, state, i) for i in range(task.n_cubes))


# --- the optimal expert ----------------------------------------------------------------------
@dataclass(frozen=True)
class Structure:
    """The misplaced cubes of a state split into chain heads, other chain members and cycles."""

    misplaced: tuple[int, ...]
    heads: tuple[int, ...]
    cycles: tuple[tuple[int, ...], ...]
    blocker: dict[int, int]  # misplaced cube -> the (lowest) cube standing on its goal
    blockers: dict[int, tuple[int, ...]]  # misplaced cube -> every cube standing on its goal

    @property
    def in_cycles(self) -> tuple[int, ...]:
        return tuple(c for cyc in self.cycles for c in cyc)


class _Occupancy:
    """Which cubes stand on a position: a dict lookup on the grid, a scan in the continuous
    domain (the expert runs at N = 128, G = 64, so O(N) per query would be O(N^2) per step)."""

    def __init__(self, domain: Domain, state: State) -> None:
        self.domain, self.state = domain, state
        self.cells = (
            {}
            if domain.continuous
            else {p: i for i, p in enumerate(state.positions) if p is not None}
        )

    def at(self, p: Pos, skip: int | None = None) -> tuple[int, ...]:
        if not self.domain.continuous:
            j = self.cells.get((p[0], p[1]))
            return () if j is None or j == skip else (j,)
        return tuple(
            j
            for j, q in enumerate(self.state.positions)
            if j != skip and q is not None and self.domain.collide(p, q)
        )

    def free(self, p: Pos) -> bool:
        return self.domain.in_bounds(p) and not self.at(p)


def structure(domain: Domain, task: Task, state: State) -> Structure:
    """Chains and cycles among the cubes on the table (the held cube points, nobody at it)."""
    occ = _Occupancy(domain, state)
    n = task.n_cubes
    misplaced = tuple(i for i in range(n) if not at_goal(domain, task, state, i))
    mis = set(misplaced)
    blockers = {i: b for i in misplaced if (b := occ.at(task.goal[i], skip=i))}
    blocker = {i: b[0] for i, b in blockers.items()}
    heads = tuple(i for i in misplaced if i not in blocker and state.positions[i] is not None)
    cycles: list[tuple[int, ...]] = []
    seen: set[int] = set()
    for i in misplaced:
        if i in seen or state.positions[i] is None:
            continue
        path: list[int] = []
        j: int | None = i
        while j is not None and j in mis and j not in seen and j not in path:
            path.append(j)
            j = blocker.get(j)
        if j is not None and j in path:
            cycles.append(tuple(path[path.index(j) :]))
        seen.update(path)
    return Structure(misplaced, heads, tuple(cycles), blocker, blockers)


def chain_head(domain: Domain, task: Task, state: State, cube: int) -> int | None:
    """The head of ``cube``'s chain: follow goal-blockers until a cube whose goal is free."""
    return _head(structure(domain, task, state), cube)


def _head(s: Structure, cube: int) -> int | None:
    seen = {cube}
    j = s.blocker.get(cube)
    while j is not None and j not in seen:
        seen.add(j)
        if j not in s.blocker:
            return j
        j = s.blocker.get(j)
    return None


def optimal_cost(domain: Domain, task: Task, state: State) -> int:
    """Primitives an optimal plan needs from ``state`` without failures, ``Done`` excluded
    (continuous domain: the length of the expert's failure-free plan)."""
    if domain.continuous:
        return _expert_plan_length(domain, task, state)
    s = structure(domain, task, state)
    table = [i for i in s.misplaced if state.positions[i] is not None]
    cost = 2 * (len(table) + len(s.cycles))
    if state.held is not None:
        cost += 3 if state.held in s.blocker else 1
    return cost


def _expert_plan_length(domain: Domain, task: Task, state: State) -> int:
    steps = 0
    limit = 6 * task.n_cubes + 6  # each cube is moved at most twice (parked, then placed)
    while (a := expert_action(domain, task, state)) != DONE:
        state = domain.apply(state, a)
        steps += 1
        if steps > limit:
            raise AssertionError("the continuous expert did not finish its own plan")
    return steps


def parking_cells(domain: Domain, task: Task, state: State) -> Iterator[Pos]:
    """Free cells where the held cube can wait without closing a cycle: the buffer first, then
    free cells that block no goal, then goals other than the held cube's chain head's."""
    assert state.held is not None
    occ = _Occupancy(domain, state)
    if occ.free(task.temp):
        yield task.temp
    buffer = (task.temp[0], task.temp[1])
    yield from (
        c
        for c in _points(domain)
        if c != buffer and occ.free(c) and not _blocks_goal(domain, task, c)
    )
    if domain.continuous:  # points that block only goals whose cubes are already placed
        yield from (
            c for c in _points(domain) if occ.free(c) and _blocks_placed(domain, task, state, c)
        )
        return
    head = _head(structure(domain, task, state), state.held)
    yield from (g for i, g in enumerate(task.goal) if i != head and occ.free(g))


def _blocks_goal(domain: Domain, task: Task, c: Pos) -> bool:
    if not domain.continuous:
        return c in _goal_set(task)
    return any(domain.collide(c, g) for g in task.goal)


def _blocks_placed(domain: Domain, task: Task, state: State, c: Pos) -> bool:
    hit = [i for i, g in enumerate(task.goal) if domain.collide(c, g)]
    return bool(hit) and all(at_goal(domain, task, state, i) for i in hit)


def _goal_set(task: Task) -> set[Pos]:
    return {(g[0], g[1]) for g in task.goal}


def _points(domain: Domain) -> Iterator[Pos]:
    """Candidate parking positions: every cell, or a half-cell lattice of [0,1]^2."""
    g = domain.grid
    if domain.continuous:  # a lattice at half a cell width stands in for "any free point"
        k = 2 * g
        axis = [float(v) for v in ((np.arange(k) + 0.5) / k).astype(np.float32)]  # as observed
        for x in axis:
            for y in axis:
                yield (x, y)
        return
    for x in range(g):
        for y in range(g):
            yield (float(x), float(y))


def optimal_actions(domain: Domain, task: Task, state: State) -> list[Action]:
    """Every action that keeps the plan optimal (parking lists every allowed cell; in the
    continuous domain, the expert's candidate points)."""
    if state.held is not None:
        h = state.held
        if _Occupancy(domain, state).free(task.goal[h]):
            return [place(*task.goal[h])]
        return [place(*c) for c in parking_cells(domain, task, state)]
    s = structure(domain, task, state)
    if not s.misplaced:
        return [DONE]
    if s.heads or s.cycles or not domain.continuous:
        return [pick(i) for i in sorted({*s.heads, *s.in_cycles})]
    return [pick(i) for i in sorted({j for b in s.blockers.values() for j in b})]


def is_optimal(domain: Domain, task: Task, state: State, action: Action) -> bool:
    """Whether ``action`` is one of the optimal actions (a place is checked by rule: on the
    goal, within :data:`TOLERANCE` if continuous, or a parking cell that closes no cycle)."""
    if state.held is not None and action.target is not None:
        h, t = state.held, action.target
        occ = _Occupancy(domain, state)
        if not occ.free(t):
            return False
        if occ.free(task.goal[h]):
            moved = State(tuple(t if i == h else p for i, p in enumerate(state.positions)))
            return at_goal(domain, task, moved, h)
        if domain.continuous:
            return not _blocks_goal(domain, task, t) or _blocks_placed(domain, task, state, t)
        head = chain_head(domain, task, state, h)
        return head is None or not domain.collide(t, task.goal[head])
    return action in optimal_actions(domain, task, state)


def expert_action(domain: Domain, task: Task, state: State) -> Action:
    """The expert's choice: chain heads before cycles, lowest index first; park on the buffer."""
    if state.held is not None:
        return next(iter(_held_actions(domain, task, state)))
    s = structure(domain, task, state)
    if not s.misplaced:
        return DONE
    if s.heads:
        return pick(min(s.heads))
    if s.cycles:
        return pick(min(s.in_cycles))
    # continuous only: every goal is blocked, by placed cubes or outside the first-blocker graph
    mis = [j for b in s.blockers.values() for j in b if j in set(s.misplaced)]
    return pick(min(mis or [j for b in s.blockers.values() for j in b]))


def _held_actions(domain: Domain, task: Task, state: State) -> Iterator[Action]:
    h = state.held
    assert h is not None
    if _Occupancy(domain, state).free(task.goal[h]):
        yield place(*task.goal[h])
        return
    for c in parking_cells(domain, task, state):
        yield place(*c)
    raise NeuroplannerError("no free position to park the held cube")


# --- disturbances ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Disturbance:
    """With probability ``q`` per step someone else moves one table cube to a random free cell."""

    q: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.q, bool | np.bool_) or not isinstance(self.q, int | float | np.number):
            raise NeuroplannerError(f"disturbance probability must be a number, got {self.q!r}")
        if not 0.0 <= self.q < 1.0:
            raise NeuroplannerError(f"disturbance probability {self.q} is out of range: use [0, 1)")

    def apply(self, domain: Domain, state: State, rng: np.random.Generator) -> State:
        """The state after this step's disturbance draw (unchanged with probability 1 - q)."""
        if self.q == 0.0 or rng.random() >= self.q:
            return state
        on_table = [i for i, p in enumerate(state.positions) if p is not None]
        if not on_table:
            return state
        i = int(rng.choice(on_table))
        here = state.positions[i]
        assert here is not None
        drop = domain.random_free(rng, state, avoid=[here])
        pos = list(state.positions)
        pos[i] = drop
        return State(tuple(pos), state.held)
