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

:func:`optimal_actions` lists every optimal action (metrics count any of them as right);
:func:`expert_action` picks one deterministically; :func:`optimal_cost` is the number of
primitives an optimal plan needs without failures, ``Done`` excluded.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import DONE, Action, Domain, Pos, State, Task, pick, place


# --- tasks -----------------------------------------------------------------------------------
def random_task(domain: Domain, n_cubes: int, rng: np.random.Generator) -> Task:
    """Uniform random start and goal arrangements of ``n_cubes`` plus a buffer free in both.

    Goals are drawn independently of starts, so chains and cycles of every length occur; the
    buffer is a position clear of every start and every goal.
    """
    if n_cubes < 1:
        raise NeuroplannerError(f"a rearrangement needs at least one cube, got {n_cubes}")
    if not domain.continuous and n_cubes > domain.grid**2 - 1:
        raise NeuroplannerError(
            f"{n_cubes} cubes do not fit a {domain.grid}x{domain.grid} grid with a free buffer: "
            f"use at most {domain.grid**2 - 1}"
        )
    empty = State((), None)
    start = _clear_positions(domain, rng, n_cubes, empty, [])
    goal = _clear_positions(domain, rng, n_cubes, empty, [])
    buffer = domain.random_free(rng, empty, avoid=[*start, *goal])
    return Task(start=tuple(start), goal=tuple(goal), temp=buffer)


def _clear_positions(
    domain: Domain, rng: np.random.Generator, n: int, state: State, avoid: list[Pos]
) -> list[Pos]:
    if not domain.continuous:  # sample cells without replacement: exact and fast at any density
        cells = rng.choice(domain.grid**2, size=n, replace=False)
        return [(float(c // domain.grid), float(c % domain.grid)) for c in cells]
    out: list[Pos] = []
    for _ in range(n):
        out.append(domain.random_free(rng, state, avoid=[*avoid, *out]))
    return out


def check_task(domain: Domain, task: Task) -> None:
    """Raise :class:`NeuroplannerError` unless ``task`` is a legal rearrangement task."""
    n = task.n_cubes
    if n < 1 or len(task.goal) != n:
        raise NeuroplannerError(
            f"a task needs one goal per cube: {n} cubes, {len(task.goal)} goals"
        )
    for name, group in (("start", task.start), ("goal", task.goal)):
        for i, p in enumerate(group):
            if not domain.in_bounds(p):
                raise NeuroplannerError(f"{name} position {p} of cube {i} is off the table")
            if any(domain.collide(p, q) for q in group[:i]):
                raise NeuroplannerError(f"two cubes share the {name} position {p}")
    if not domain.in_bounds(task.temp) or any(
        domain.collide(task.temp, q) for q in (*task.start, *task.goal)
    ):
        raise NeuroplannerError(
            f"the buffer {task.temp} must be on the table, free at start and goal"
        )


# --- the optimal expert ----------------------------------------------------------------------
@dataclass(frozen=True)
class Structure:
    """The misplaced cubes of a state split into chain heads, other chain members and cycles."""

    misplaced: tuple[int, ...]
    heads: tuple[int, ...]
    cycles: tuple[tuple[int, ...], ...]
    blocker: dict[int, int]  # misplaced cube -> the cube standing on its goal

    @property
    def in_cycles(self) -> tuple[int, ...]:
        return tuple(c for cyc in self.cycles for c in cyc)


def _occupant(domain: Domain, state: State, p: Pos, skip: int) -> int | None:
    for j, q in enumerate(state.positions):
        if j != skip and q is not None and domain.collide(p, q):
            return j
    return None


def structure(domain: Domain, task: Task, state: State) -> Structure:
    """Chains and cycles among the cubes on the table (the held cube points, nobody at it)."""
    n = task.n_cubes
    misplaced = tuple(
        i
        for i in range(n)
        if (p := state.positions[i]) is None or not domain.collide(p, task.goal[i])
    )
    blocker: dict[int, int] = {}
    for i in misplaced:
        occupant = _occupant(domain, state, task.goal[i], skip=i)
        if occupant is not None:
            blocker[i] = occupant
    heads = tuple(i for i in misplaced if i not in blocker and state.positions[i] is not None)
    cycles: list[tuple[int, ...]] = []
    seen: set[int] = set()
    for i in misplaced:
        if i in seen or state.positions[i] is None:
            continue
        path: list[int] = []
        j: int | None = i
        while j is not None and j not in seen and j not in path:
            path.append(j)
            j = blocker.get(j)
        if j is not None and j in path:
            cycles.append(tuple(path[path.index(j) :]))
        seen.update(path)
    return Structure(misplaced, heads, tuple(cycles), blocker)


def chain_head(domain: Domain, task: Task, state: State, cube: int) -> int | None:
    """The head of ``cube``'s chain: follow goal-blockers until a cube whose goal is free."""
    s = structure(domain, task, state)
    seen = {cube}
    j = s.blocker.get(cube)
    while j is not None and j not in seen:
        seen.add(j)
        if j not in s.blocker:
            return j
        j = s.blocker.get(j)
    return None


def optimal_cost(domain: Domain, task: Task, state: State) -> int:
    """Primitives an optimal plan needs from ``state`` without failures, ``Done`` excluded."""
    s = structure(domain, task, state)
    table = [i for i in s.misplaced if state.positions[i] is not None]
    cost = 2 * (len(table) + len(s.cycles))
    if state.held is not None:
        blocked = _occupant(domain, state, task.goal[state.held], skip=state.held) is not None
        cost += 3 if blocked else 1
    return cost


def parking_cells(domain: Domain, task: Task, state: State) -> Iterator[Pos]:
    """Free cells where the held cube can wait without closing a cycle: the buffer first, then
    free cells that are nobody's goal, then goals other than the held cube's chain head's."""
    assert state.held is not None
    yield from _free(domain, state, [task.temp])
    goals = set(task.goal)
    grid_cells = _all_cells(domain)
    yield from _free(domain, state, [c for c in grid_cells if c not in goals and c != task.temp])
    head = chain_head(domain, task, state, state.held)
    yield from _free(domain, state, [g for i, g in enumerate(task.goal) if i != head])


def _all_cells(domain: Domain) -> list[Pos]:
    g = domain.grid
    if domain.continuous:  # the lattice of cell centres stands in for "any free point"
        return [((x + 0.5) / g, (y + 0.5) / g) for x in range(g) for y in range(g)]
    return [(float(x), float(y)) for x in range(g) for y in range(g)]


def _free(domain: Domain, state: State, cells: list[Pos]) -> Iterator[Pos]:
    for c in cells:
        if domain.in_bounds(c) and domain.is_free(state, c):
            yield c


def optimal_actions(domain: Domain, task: Task, state: State) -> list[Action]:
    """Every action that keeps the plan optimal (parking lists the buffer and a few cells)."""
    s = structure(domain, task, state)
    if state.held is not None:
        h = state.held
        if _occupant(domain, state, task.goal[h], skip=h) is None:
            return [place(*task.goal[h])]
        return [place(*c) for c in parking_cells(domain, task, state)]
    if not s.misplaced:
        return [DONE]
    return [pick(i) for i in sorted({*s.heads, *s.in_cycles})]


def is_optimal(domain: Domain, task: Task, state: State, action: Action) -> bool:
    """Whether ``action`` is one of the optimal actions (a parking place is checked by rule)."""
    if state.held is not None and action.target is not None:
        h, t = state.held, action.target
        if _occupant(domain, state, task.goal[h], skip=h) is None:
            return domain.collide(t, task.goal[h]) and domain.is_free(state, t)
        if not (domain.in_bounds(t) and domain.is_free(state, t)):
            return False
        head = chain_head(domain, task, state, h)
        return head is None or not domain.collide(t, task.goal[head])
    return action in optimal_actions(domain, task, state)


def expert_action(domain: Domain, task: Task, state: State) -> Action:
    """The expert's choice: chain heads before cycles, lowest index first; park on the buffer."""
    s = structure(domain, task, state)
    if state.held is not None:
        return optimal_actions(domain, task, state)[0]
    if not s.misplaced:
        return DONE
    if s.heads:
        return pick(min(s.heads))
    return pick(min(s.in_cycles))


# --- disturbances ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Disturbance:
    """With probability ``q`` per step someone else moves one table cube to a random free cell."""

    q: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.q < 1.0:
            raise NeuroplannerError(f"disturbance probability {self.q} is out of range: use [0, 1)")

    def apply(self, domain: Domain, state: State, rng: np.random.Generator) -> State:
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
