"""``RearrangeVectorEnv``: the grid rearrangement as a ``gymnasium.vector.VectorEnv`` of arrays.

Thousands of episodes at once, in numpy: the world is held as arrays over rows (cube cells,
the gripper, an occupancy grid), so the big conditions (128 cubes on 32x32, 1,000 episodes)
cost seconds, not hours. :func:`neuroplanner.world.harness.run_vector` drives it with any
:class:`~neuroplanner.world.policy.BatchPolicy` of the batch types of
:mod:`neuroplanner.world.rearrange_batch`: ``reset_batch(TaskBatch)``, then
``act_batch(StateBatch, rows) -> ActionBatch`` for the live rows. An action batch covers every
row; a row whose ``kind`` is -1 takes no step (:meth:`RearrangeVectorEnv.row_actions` builds
one from the live rows' actions), so a row ends once (Gymnasium's ``DISABLED`` autoreset: an
ended row is not stepped again until the next ``reset``).

Same draws for every planner. Whether an attempt fails, and where a failed place drops its
cube, is a pure function of (episode seed, attempt index); whether a disturbance happens at a
step, which cube it moves and where, of (episode seed, step). Two planners that take equally
good actions therefore meet the same failures. Each step also reports what the optimal
planner would say: whether the decision was optimal, and what a failure or disturbance added
to the optimal cost-to-go (``optimal_added``), so a record's steps over the optimal steps *on
its own trajectory* is exact.

A cell is stored as its index ``x * G + y``; a held cube's cell is -1. Primitive kinds are the
values of :class:`~neuroplanner.world.domain.Primitive` (Pick 0, Place 1, Done 2). The
per-step ``infos`` are arrays over rows (every key with its ``_key`` mask, the rows stepped):
``is_success``, ``failed``, ``inapplicable``, ``disturbed``, ``suboptimal``,
``optimal_added``, ``done_unsolved``, ``truncated``; :meth:`RearrangeVectorEnv.tally_rows` adds
them to the harness's per-row counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Self

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.rearrange import step_budget
from neuroplanner.world.rearrange_batch import (
    PICK,
    STOP,
    ActionBatch,
    StateBatch,
    TaskBatch,
    occupancy,
    tasks_for,
)
from neuroplanner.world.rearrange_batch_expert import (
    applicable,
    batch_optimal_cost,
    batch_structure,
    optimal_mask,
    structure_cost,
)
from neuroplanner.world.rearrange_env import check_settings

# --- the draws: pure functions of (episode seed, index) --------------------------------------
_FAIL, _DROP, _DIST, _DIST_CUBE, _DIST_CELL = range(5)


def _mix(z: np.ndarray) -> np.ndarray:
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def uniform(seeds: np.ndarray, index: np.ndarray, stream: int) -> np.ndarray:
    """A uniform [0, 1) number per row that depends only on (seed, index, stream) (splitmix64)."""
    with np.errstate(over="ignore"):
        z = _mix(np.asarray(seeds, np.int64).astype(np.uint64) + np.uint64(stream << 56))
        z = _mix(z ^ np.asarray(index, np.int64).astype(np.uint64))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


def _kth_true(mask: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Per row, the index of the ``floor(u * count)``-th True entry of ``mask`` (E, M)."""
    count = mask.sum(1)
    k = np.minimum((u * count).astype(np.int64), np.maximum(count - 1, 0))
    csum = np.cumsum(mask, 1)
    return (csum > k[:, None]).argmax(1)


# --- the world's arrays ------------------------------------------------------------------------
@dataclass
class Counts:
    """Per-row counts of one step (or of whole episodes): index = row."""

    success: np.ndarray
    steps: np.ndarray
    optimal_ref: np.ndarray  # steps an optimal planner needs (per step: what the draws added)
    failures: np.ndarray
    disturbances: np.ndarray
    inapplicable: np.ndarray
    suboptimal: np.ndarray  # decisions that were not optimal
    done_unsolved: np.ndarray  # 1 where the episode ended with Done on an unsolved table
    truncated: np.ndarray

    @classmethod
    def empty(cls, e: int) -> Self:
        z = lambda dt=np.int64: np.zeros(e, dt)  # noqa: E731
        return cls(z(bool), z(), z(), z(), z(), z(), z(), z(), z(bool))


@dataclass
class BatchWorld:
    """The arrays a step mutates: cube cells, the gripper, the occupancy grid."""

    tasks: TaskBatch
    pos: np.ndarray
    held: np.ndarray
    occ: np.ndarray

    def solved(self, rows: np.ndarray) -> np.ndarray:
        return (self.held[rows] < 0) & (self.pos[rows] == self.tasks.goal[rows]).all(1)

    def cost(self, rows: np.ndarray) -> np.ndarray:
        goal = self.tasks.goal[rows]
        return batch_optimal_cost(goal, self.pos[rows], self.held[rows], self.occ, rows)

    def step(
        self,
        rows: np.ndarray,
        acts: ActionBatch,
        cost: np.ndarray,
        attempts: np.ndarray,
        p: float,
        out: Counts,
    ) -> np.ndarray:
        """Apply Pick/Place to ``rows``; inapplicable ones change nothing (shield off).
        Returns the rows whose attempt failed."""
        ok = applicable(self.held[rows], self.occ, acts, self.tasks.n_cubes, rows)
        ok &= acts.kind != STOP  # Done rows never reach here; nothing to apply for them
        is_pick = acts.kind == PICK
        t = acts.cell
        out.inapplicable[rows[~ok]] += 1
        rows, acts, is_pick, t, cost = rows[ok], _take(acts, ok), is_pick[ok], t[ok], cost[ok]
        seeds = self.tasks.seeds[rows]
        fail = uniform(seeds, attempts[rows], _FAIL) < p
        drop_u = uniform(seeds, attempts[rows], _DROP)
        attempts[rows] += 1
        out.failures[rows] += fail
        before = cost[fail]
        pk = rows[is_pick & ~fail]  # a failed pick changes nothing
        cubes = acts.cube[is_pick & ~fail]
        self.occ[pk, self.pos[pk, cubes]] = -1
        self.pos[pk, cubes] = -1
        self.held[pk] = cubes
        pl = ~is_pick
        target = t[pl].copy()
        fr = fail[pl]
        if fr.any():  # a failed place: a uniformly random free cell other than the target
            free = self.occ[rows[pl][fr]] < 0
            free[np.arange(int(fr.sum())), target[fr]] = False
            target[fr] = _kth_true(free, drop_u[pl][fr])
        prow = rows[pl]
        hc = self.held[prow]
        self.pos[prow, hc] = target
        self.occ[prow, target] = hc
        self.held[prow] = -1
        out.optimal_ref[rows[fail]] += 1 + self.cost(rows[fail]) - before
        return rows[fail]

    def disturb(self, rows: np.ndarray, step: np.ndarray, q: float, out: Counts) -> None:
        """With probability q per step, one table cube moves to a uniformly random free cell."""
        if q == 0.0 or not len(rows):
            return
        seeds = self.tasks.seeds[rows]
        hit = uniform(seeds, step, _DIST) < q
        hit[hit] = (self.pos[rows[hit]] >= 0).any(1)  # someone must be on the table
        rows, seeds, step = rows[hit], seeds[hit], step[hit]
        if not len(rows):
            return
        before = self.cost(rows)
        cube = _kth_true(self.pos[rows] >= 0, uniform(seeds, step, _DIST_CUBE))
        dest = _kth_true(self.occ[rows] < 0, uniform(seeds, step, _DIST_CELL))
        self.occ[rows, self.pos[rows, cube]] = -1
        self.pos[rows, cube] = dest
        self.occ[rows, dest] = cube
        out.disturbances[rows] += 1
        out.optimal_ref[rows] += self.cost(rows) - before


def _take(acts: ActionBatch, m: np.ndarray) -> ActionBatch:
    return ActionBatch(acts.kind[m], acts.cube[m], acts.cell[m])


class _Log:
    """Every decision of every row, as arrays (E, budget), for the failing traces."""

    def __init__(self, rows: int, budget: int) -> None:
        self.kind = np.zeros((rows, budget), np.int8)
        self.cube = np.zeros((rows, budget), np.int32)
        self.cell = np.zeros((rows, budget), np.int32)
        self.failed = np.zeros((rows, budget), bool)

    def write(self, rows: np.ndarray, t: np.ndarray, acts: ActionBatch) -> None:
        self.kind[rows, t], self.cube[rows, t], self.cell[rows, t] = acts.kind, acts.cube, acts.cell

    def episode(self, r: int, steps: int, grid: int) -> list[tuple[str, bool]]:
        acts = ActionBatch(self.kind[r, :steps], self.cube[r, :steps], self.cell[r, :steps])
        return [(str(acts.action(i, grid)), bool(self.failed[r, i])) for i in range(steps)]


# (info key, the harness's extra it adds to): one step's counts
TALLY = (
    ("failed", "failures"),
    ("inapplicable", "inapplicable"),
    ("disturbed", "disturbances"),
    ("suboptimal", "suboptimal"),
    ("optimal_added", "optimal_added"),
    ("done_unsolved", "done_unsolved"),
    ("truncated", "truncated"),
)


class RearrangeVectorEnv(VectorEnv):
    """``num_envs`` grid rearrangements of ``cubes`` cubes on ``grid`` x ``grid``, failure
    ``p`` per attempt, disturbance ``q`` per step, ``max_steps`` per episode (default 20 N +
    100); ``task`` ``"rearrange"`` (random tasks) or ``"swap"`` (the thesis's, 2 cubes).

    ``reset(seed=seeds)`` draws row ``i``'s task from ``seeds[i]`` (an int ``s``: ``s + i``),
    or takes ``options={"tasks": TaskBatch}`` (whose ``seeds`` then seed the draws). The
    observation is a :class:`StateBatch` over every row (the arrays of the
    ``{"pos", "held"}`` space, not copies: take rows before the next step); the action an
    :class:`ActionBatch` over every row, ``kind`` -1 for a row that takes no step."""

    metadata = {"autoreset_mode": AutoresetMode.DISABLED}

    def __init__(
        self,
        num_envs: int,
        cubes: int = 4,
        grid: int = 10,
        p: float = 0.0,
        q: float = 0.0,
        max_steps: int | None = None,
        task: str = "rearrange",
    ) -> None:
        check_settings(cubes, grid, p, q, max_steps)
        self.num_envs = num_envs
        self.n_cubes, self.grid, self.p, self.q, self.kind = cubes, grid, p, q, task
        self.budget = step_budget(cubes) if max_steps is None else max_steps
        cells = grid * grid
        self.single_observation_space = spaces.Dict(
            {
                "pos": spaces.Box(-1, cells - 1, (cubes,), np.int64),
                "held": spaces.Box(-1, cubes - 1, (), np.int64),
            }
        )
        self.single_action_space = spaces.Dict(
            {
                "kind": spaces.Box(-1, STOP, (), np.int64),
                "cube": spaces.Box(-1, cubes - 1, (), np.int64),
                "cell": spaces.Box(-1, cells - 1, (), np.int64),
            }
        )
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.tasks: TaskBatch | None = None

    @property
    def task(self) -> TaskBatch | None:
        """Every row's task, as one batch (what ``reset_batch`` is told)."""
        return self.tasks

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[StateBatch, dict[str, Any]]:
        e = self.num_envs
        tasks = (options or {}).get("tasks")
        if tasks is None:
            base = 0 if seed is None else seed
            seeds = (
                base + np.arange(e, dtype=np.int64)
                if isinstance(base, int | np.integer)
                else np.asarray(base, np.int64)
            )
            tasks = tasks_for(self.n_cubes, self.grid, seeds, self.kind)
        if tasks.episodes != e or tasks.n_cubes != self.n_cubes or tasks.grid != self.grid:
            raise NeuroplannerError(
                f"{tasks.episodes} tasks of {tasks.n_cubes} cubes on {tasks.grid}x{tasks.grid} "
                f"for {e} rows of {self.n_cubes} cubes on {self.grid}x{self.grid}"
            )
        self.tasks = tasks
        pos = tasks.start.copy()
        held = np.full(e, -1, np.int64)
        self.world = BatchWorld(tasks, pos, held, occupancy(pos, self.grid**2))
        self.attempts = np.zeros(e, np.int64)
        self.t = np.zeros(e, np.int64)
        self.ended = np.zeros(e, bool)
        self.log = _Log(e, self.budget)
        return StateBatch(pos, held), {}

    def row_actions(self, rows: np.ndarray, acts: ActionBatch) -> ActionBatch:
        """The action over every row: ``acts[i]`` at row ``rows[i]``, no step elsewhere."""
        if len(acts.kind) != len(rows):
            raise NeuroplannerError(f"{len(acts.kind)} actions for {len(rows)} rows")
        e = self.num_envs
        kind, cube, cell = np.full(e, -1, np.int64), np.full(e, -1, np.int64), np.zeros(e, np.int64)
        kind[rows], cube[rows], cell[rows] = acts.kind, acts.cube, acts.cell
        return ActionBatch(kind, cube, cell)

    def step(
        self, actions: ActionBatch
    ) -> tuple[StateBatch, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self.tasks is None:
            raise NeuroplannerError("call reset() before step()")
        w, e = self.world, self.num_envs
        rows = np.flatnonzero(actions.kind >= 0)
        if self.ended[rows].any():
            raise NeuroplannerError("a row whose episode ended was given an action: reset first")
        acts = _take(actions, rows)
        out = Counts.empty(e)
        pos, held = w.pos[rows], w.held[rows]
        sub = self.tasks.take(rows)
        s = batch_structure(sub.goal, pos, w.occ, rows)
        out.suboptimal[rows] += ~optimal_mask(sub, StateBatch(pos, held), acts, w.occ, rows, s)
        cost = structure_cost(s, pos, held)
        self.t[rows] += 1
        self.log.write(rows, self.t[rows] - 1, acts)
        stop = acts.kind == STOP
        solved = w.solved(rows)
        out.success[rows[stop]] = solved[stop]
        out.done_unsolved[rows[stop & ~solved]] += 1
        terms = np.zeros(e, bool)
        terms[rows[stop]] = True
        act_rows = rows[~stop]
        failed = w.step(act_rows, _take(acts, ~stop), cost[~stop], self.attempts, self.p, out)
        self.log.failed[failed, self.t[failed] - 1] = True
        w.disturb(act_rows, self.t[act_rows] - 1, self.q, out)
        out.truncated[act_rows] = self.t[act_rows] >= self.budget
        self.ended |= terms | out.truncated
        mask = np.zeros(e, bool)
        mask[rows] = True
        infos: dict[str, Any] = {
            "is_success": out.success,
            "failed": out.failures,
            "inapplicable": out.inapplicable,
            "disturbed": out.disturbances,
            "suboptimal": out.suboptimal,
            "optimal_added": out.optimal_ref,
            "done_unsolved": out.done_unsolved,
            "truncated": out.truncated,
        }
        for k in list(infos):
            infos[f"_{k}"] = mask
        obs = StateBatch(w.pos, w.held)
        return obs, out.success.astype(np.float64), terms, out.truncated.copy(), infos

    def tally_rows(
        self, extras: dict[str, np.ndarray], infos: dict[str, Any], rows: np.ndarray
    ) -> None:
        """Add one step's counts to the harness's per-row counts (rows not stepped add 0)."""
        for key, name in TALLY:
            total = extras.get(name)
            if total is None:
                total = extras[name] = np.zeros(self.num_envs, np.int64)
            total += infos[key]

    def trace(self, row: int, steps: int) -> list[tuple[str, bool]]:
        """Row ``row``'s first ``steps`` decisions as (action, failed) pairs."""
        return self.log.episode(row, steps, self.grid)
