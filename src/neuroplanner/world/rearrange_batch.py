"""Batched tasks, states and actions of the grid rearrangement: arrays over episodes.

A cell is stored as its index ``x * G + y``; a held cube's cell is -1. Primitive kinds are the
values of :class:`~neuroplanner.world.domain.Primitive` (Pick 0, Place 1, Done 2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import (
    DONE,
    Action,
    Domain,
    Pos,
    Primitive,
    State,
    Task,
    pick,
    place,
    random_swap_task,
)
from neuroplanner.world.rearrange import random_task

PICK, PLACE, STOP = int(Primitive.PICK), int(Primitive.PLACE), int(Primitive.DONE)
EVAL_SEED = 7_000_000  # episode e of a condition is seeded EVAL_SEED + e: far from training seeds


# --- batched tasks, states and actions -------------------------------------------------------
@dataclass(frozen=True)
class TaskBatch:
    """``E`` tasks of ``N`` cubes on one ``grid``: start and goal cells (E, N), buffers (E,)."""

    grid: int
    start: np.ndarray
    goal: np.ndarray
    buffer: np.ndarray
    seeds: np.ndarray

    @property
    def episodes(self) -> int:
        return len(self.goal)

    @property
    def n_cubes(self) -> int:
        return int(self.goal.shape[1])

    @property
    def domain(self) -> Domain:
        return Domain(self.grid)

    def task(self, e: int) -> Task:
        """Episode ``e`` as a plain :class:`Task` (the buffer is its ``temp``)."""
        g = self.grid
        return Task(
            start=tuple(cell_pos(c, g) for c in self.start[e]),
            goal=tuple(cell_pos(c, g) for c in self.goal[e]),
            temp=cell_pos(self.buffer[e], g),
        )

    def take(self, rows: np.ndarray) -> TaskBatch:
        return TaskBatch(
            self.grid, self.start[rows], self.goal[rows], self.buffer[rows], self.seeds[rows]
        )


@dataclass
class StateBatch:
    """Cube cells (E, N), -1 while held, and the held cube (E,), -1 for an empty hand."""

    pos: np.ndarray
    held: np.ndarray

    def state(self, e: int, grid: int) -> State:
        h = int(self.held[e])
        return State(
            tuple(None if c < 0 else cell_pos(c, grid) for c in self.pos[e]), h if h >= 0 else None
        )

    def take(self, rows: np.ndarray) -> StateBatch:
        return StateBatch(self.pos[rows].copy(), self.held[rows].copy())


@dataclass(frozen=True)
class ActionBatch:
    """One action per row: ``kind`` (Primitive value), ``cube`` for Pick, ``cell`` for Place."""

    kind: np.ndarray
    cube: np.ndarray
    cell: np.ndarray

    @staticmethod
    def of(actions: Sequence[Action], grid: int) -> ActionBatch:
        kind = np.array([int(a.kind) for a in actions], dtype=np.int64)
        cube = np.array([-1 if a.cube is None else a.cube for a in actions], dtype=np.int64)
        cell = np.array([pos_cell(a.target, grid) for a in actions], dtype=np.int64)
        return ActionBatch(kind, cube, cell)

    def take(self, rows: np.ndarray) -> ActionBatch:
        return ActionBatch(self.kind[rows], self.cube[rows], self.cell[rows])

    def action(self, b: int, grid: int) -> Action:
        k = int(self.kind[b])
        if k == PICK:
            return pick(int(self.cube[b]))
        if k == PLACE:
            return place(*cell_pos(int(self.cell[b]), grid))
        return DONE


def cell_pos(c: int, grid: int) -> Pos:
    return (float(int(c) // grid), float(int(c) % grid))


def pos_cell(p: Pos | None, grid: int) -> int:
    """The cell index of ``p``; -1 for no target or a point off the grid."""
    if p is None:
        return -1
    x, y = p
    if not (float(x).is_integer() and float(y).is_integer() and 0 <= x < grid and 0 <= y < grid):
        return -1
    return int(x) * grid + int(y)


def occupancy(pos: np.ndarray, cells: int) -> np.ndarray:
    """(E, cells) grid of which cube stands where, -1 for a free cell."""
    e, n = pos.shape
    occ = np.full((e, cells), -1, dtype=np.int16)  # at most 4096 cells on a 64x64 grid
    rr, cc = np.nonzero(pos >= 0)
    occ[rr, pos[rr, cc]] = cc
    return occ


# --- tasks for a condition -------------------------------------------------------------------
def make_tasks(
    n_cubes: int, grid: int, episodes: int, seed: int, kind: str = "rearrange"
) -> TaskBatch:
    """Episode ``e`` is :func:`random_task` (or the thesis's swap) drawn with seed ``seed + e``,
    so any other harness that seeds the same way meets the same tasks."""
    return tasks_for(n_cubes, grid, seed + np.arange(episodes, dtype=np.int64), kind)


def tasks_for(n_cubes: int, grid: int, seeds: np.ndarray, kind: str = "rearrange") -> TaskBatch:
    """Row ``e`` is :func:`random_task` (or the thesis's swap) drawn with seed ``seeds[e]``."""
    dom = Domain(grid)
    if kind not in ("rearrange", "swap"):
        raise NeuroplannerError(f"unknown task kind {kind!r}: use rearrange or swap")
    if kind == "swap" and n_cubes != 2:
        raise NeuroplannerError("the swap task has exactly 2 cubes")
    episodes = len(seeds)
    start = np.empty((episodes, n_cubes), np.int64)
    goal = np.empty((episodes, n_cubes), np.int64)
    buffer = np.empty(episodes, np.int64)
    for e, s in enumerate(seeds):
        rng = np.random.default_rng(int(s))
        t = random_swap_task(dom, rng) if kind == "swap" else random_task(dom, n_cubes, rng)
        start[e] = [pos_cell(p, grid) for p in t.start]
        goal[e] = [pos_cell(p, grid) for p in t.goal]
        buffer[e] = pos_cell(t.temp, grid)
    return TaskBatch(grid, start, goal, buffer, np.asarray(seeds, np.int64))


def tasks_from(tasks: Sequence[Task], grid: int, seeds: np.ndarray | None = None) -> TaskBatch:
    """A :class:`TaskBatch` from plain tasks (all with the same number of cubes)."""
    start = np.array([[pos_cell(p, grid) for p in t.start] for t in tasks], np.int64)
    goal = np.array([[pos_cell(p, grid) for p in t.goal] for t in tasks], np.int64)
    buffer = np.array([pos_cell(t.temp, grid) for t in tasks], np.int64)
    seeds = np.arange(len(tasks), dtype=np.int64) if seeds is None else seeds
    return TaskBatch(grid, start, goal, buffer, seeds)
