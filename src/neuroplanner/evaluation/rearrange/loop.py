"""The batched closed loop of the grid rearrangement: thousands of episodes at once, in numpy.

Every planner (a learned one, the optimal expert, a classical replanner) runs through
:func:`run_condition` on the same seeded tasks. The world is held as arrays over episodes
(cube cells, the gripper, an occupancy grid), so the big conditions (128 cubes on 32x32,
1,000 episodes) cost seconds, not hours.

Same draws for every planner. Whether an attempt fails, and where a failed place drops its
cube, is a pure function of (episode seed, attempt index); whether a disturbance happens at a
step, which cube it moves and where, of (episode seed, step). Two planners that take equally
good actions therefore meet the same failures, and ``steps_over_expert`` compares each planner
with the expert on the same episodes and draws. ``steps_over_optimal`` is the exact version of
the same question: the steps an optimal planner needs along *this* planner's trajectory (the
optimal cost from the start, plus what each failure and disturbance it met added), so it is
1.0 exactly when every successful primitive moved the optimal cost-to-go down by one.

A cell is stored as its index ``x * G + y``; a held cube's cell is -1. Primitive kinds are the
values of :class:`~neuroplanner.world.domain.Primitive` (Pick 0, Place 1, Done 2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rearrange.batch import (
    EVAL_SEED,
    PICK,
    STOP,
    ActionBatch,
    StateBatch,
    TaskBatch,
    make_tasks,
    occupancy,
)
from neuroplanner.evaluation.rearrange.expert import (
    applicable,
    batch_optimal_cost,
    batch_structure,
    optimal_mask,
    structure_cost,
)
from neuroplanner.evaluation.rearrange.policies import RearrangePolicy
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.world.rearrange import step_budget

# --- the draws: pure functions of (episode seed, index) --------------------------------------
_FAIL, _DROP, _DIST, _DIST_CUBE, _DIST_CELL = range(5)
_M = np.uint64(0xFFFFFFFFFFFFFFFF)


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


# --- the closed loop --------------------------------------------------------------------------
def check_condition(n_cubes: int, p: float, q: float, episodes: int) -> None:
    """What a cell of any rearrangement table (grid or continuous) must hold, as user errors."""
    if not 0.0 <= p < 1.0 or not 0.0 <= q < 1.0:
        raise NeuroplannerError(f"p {p} and q {q} must lie in [0, 1)")
    if n_cubes < 1:
        raise NeuroplannerError(f"a rearrangement needs at least one cube, got {n_cubes}")
    if episodes < 1:
        raise NeuroplannerError(f"episodes must be at least 1, got {episodes}")


@dataclass(frozen=True)
class Condition:
    """One cell of the table: N cubes on a G x G grid, failure p, disturbance q, episodes."""

    n_cubes: int
    grid: int
    p: float = 0.0
    q: float = 0.0
    episodes: int = 1000
    seed: int = EVAL_SEED
    task: str = "rearrange"
    max_steps: int | None = None  # the step budget; None: 20 N + 100

    def __post_init__(self) -> None:
        check_condition(self.n_cubes, self.p, self.q, self.episodes)
        if self.max_steps is not None and not 1 <= self.max_steps <= 1_000_000:
            raise NeuroplannerError(f"--budget must be in 1..1000000, got {self.max_steps}")
        if not 0 <= self.seed <= 2**63 - 1 - self.episodes:
            raise NeuroplannerError(
                f"--seed must be in 0..{2**63 - 1 - self.episodes} (episode i is seeded "
                f"seed + i), got {self.seed}"
            )
        if self.n_cubes > self.grid**2 - 1:
            raise NeuroplannerError(
                f"{self.n_cubes} cubes do not fit a {self.grid}x{self.grid} grid with a buffer"
            )

    @property
    def budget(self) -> int:
        """The step budget per episode: ``max_steps``, by default 20 N + 100."""
        return step_budget(self.n_cubes) if self.max_steps is None else self.max_steps

    @property
    def name(self) -> str:
        base = "swap" if self.task == "swap" else f"N={self.n_cubes} G={self.grid}"
        return f"{base} p={self.p} q={self.q}"

    def row(self, planner: str) -> dict[str, Any]:
        """The columns that open every table row of ``planner`` on this condition (a run's,
        a skipped one's, a failed one's alike)."""
        return {
            "planner": planner,
            "condition": self.name,
            "task": self.task,
            "n_cubes": self.n_cubes,
            "grid": self.grid,
            "p": self.p,
            "q": self.q,
            "budget": self.budget,
        }


@dataclass
class Episodes:
    """Per-episode outcome arrays of one policy on one condition (index = episode)."""

    success: np.ndarray
    steps: np.ndarray
    optimal_ref: np.ndarray  # steps an optimal planner needs along this trajectory, Done included
    failures: np.ndarray
    disturbances: np.ndarray
    inapplicable: np.ndarray
    suboptimal: np.ndarray  # decisions that were not optimal
    done_unsolved: np.ndarray  # 1 where the episode ended with Done on an unsolved table
    truncated: np.ndarray
    seconds: float = 0.0
    policy_seconds: float = 0.0  # of ``seconds``, the time spent inside the policy
    trace: dict[int, list[tuple[str, bool]]] = field(default_factory=dict)

    @staticmethod
    def empty(e: int) -> Episodes:
        z = lambda dt=np.int64: np.zeros(e, dt)  # noqa: E731
        return Episodes(z(bool), z(), z(), z(), z(), z(), z(), z(), z(bool))


def run_condition(
    policy: RearrangePolicy, cond: Condition, traces: int = 3, progress: bool = False
) -> Episodes:
    """Every episode of ``cond`` at once, until Done or the step budget 20 N + 100."""
    tasks = make_tasks(cond.n_cubes, cond.grid, cond.episodes, cond.seed, cond.task)
    return run_tasks(policy, tasks, cond.p, cond.q, cond.budget, traces, progress)


def run_tasks(
    policy: RearrangePolicy,
    tasks: TaskBatch,
    p: float,
    q: float,
    budget: int,
    traces: int = 3,
    progress: bool = False,
) -> Episodes:
    """The batched closed loop over ``tasks`` (see the module docstring for the draws)."""
    e, g = tasks.episodes, tasks.grid
    cells = g * g
    pos = tasks.start.copy()
    held = np.full(e, -1, np.int64)
    occ = occupancy(pos, cells)
    attempts = np.zeros(e, np.int64)
    out = Episodes.empty(e)
    out.optimal_ref += batch_optimal_cost(tasks.goal, pos, held, occ) + 1
    log = _Log(e, budget)
    live = np.ones(e, bool)
    t0 = time.perf_counter()
    policy.reset_batch(tasks)
    world = _World(tasks, pos, held, occ)
    while live.any():
        rows = np.flatnonzero(live)
        state = StateBatch(pos[rows], held[rows])
        tp = time.perf_counter()
        acts = policy.act_batch(state.take(np.arange(len(rows))), rows)
        out.policy_seconds += time.perf_counter() - tp
        if len(acts.kind) != len(rows):
            raise NeuroplannerError(
                f"{policy.name} returned {len(acts.kind)} actions for {len(rows)} rows"
            )
        sub = tasks.take(rows)
        s = batch_structure(sub.goal, state.pos, occ, rows)
        out.suboptimal[rows] += ~optimal_mask(sub, state, acts, occ, rows, s)
        cost = structure_cost(s, state.pos, state.held)
        out.steps[rows] += 1
        log.write(rows, out.steps[rows] - 1, acts)
        stop = acts.kind == STOP
        solved = world.solved(rows)
        out.success[rows[stop]] = solved[stop]
        out.done_unsolved[rows[stop & ~solved]] += 1
        live[rows[stop]] = False
        act_rows = rows[~stop]
        failed = world.step(act_rows, _take(acts, ~stop), cost[~stop], attempts, p, out)
        log.failed[failed, out.steps[failed] - 1] = True
        world.disturb(act_rows, out.steps[act_rows] - 1, q, out)
        over = live & (out.steps >= budget)
        out.truncated[over] = True
        live[over] = False
        if progress:
            print(f"\r{policy.name}: {int(live.sum())} live", end="", flush=True)
    if progress:
        print()
    out.seconds = time.perf_counter() - t0
    for r in np.flatnonzero(~out.success)[:traces]:
        out.trace[int(r)] = log.episode(int(r), int(out.steps[r]), g)
    return out


class _Log:
    """Every decision of every episode, as arrays (E, budget), for the failing traces."""

    def __init__(self, episodes: int, budget: int) -> None:
        self.kind = np.zeros((episodes, budget), np.int8)
        self.cube = np.zeros((episodes, budget), np.int32)
        self.cell = np.zeros((episodes, budget), np.int32)
        self.failed = np.zeros((episodes, budget), bool)

    def write(self, rows: np.ndarray, t: np.ndarray, acts: ActionBatch) -> None:
        self.kind[rows, t], self.cube[rows, t], self.cell[rows, t] = acts.kind, acts.cube, acts.cell

    def episode(self, r: int, steps: int, grid: int) -> list[tuple[str, bool]]:
        acts = ActionBatch(self.kind[r, :steps], self.cube[r, :steps], self.cell[r, :steps])
        return [(str(acts.action(i, grid)), bool(self.failed[r, i])) for i in range(steps)]


def _take(acts: ActionBatch, m: np.ndarray) -> ActionBatch:
    return ActionBatch(acts.kind[m], acts.cube[m], acts.cell[m])


@dataclass
class _World:
    """The arrays the loop mutates: cube cells, the gripper, the occupancy grid."""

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
        out: Episodes,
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

    def disturb(self, rows: np.ndarray, step: np.ndarray, q: float, out: Episodes) -> None:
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


# --- the record ------------------------------------------------------------------------------
def summarize(ep: Episodes, expert: Episodes | None = None, interventions: int = 0) -> dict:
    """The rollout record (the keys of evaluation.rollout.summarize_rollouts) plus the
    rearrangement measures: steps over the optimal steps on this trajectory, suboptimal
    decisions, Done on an unsolved table, truncations, disturbances."""
    n = len(ep.success)
    ok = ep.success
    lo, hi = wilson(int(ok.sum()), n)
    over_expert: float | None
    extra: float | None
    if expert is not None:
        both = ok & expert.success
        over_expert = float(ep.steps[both].sum() / max(1, expert.steps[both].sum()))
        extra = float((ep.steps[both] - expert.steps[both]).mean()) if both.any() else 0.0
    else:  # no expert run to compare with: JSON null, not NaN
        over_expert, extra = None, None
    decisions = int(ep.steps.sum())
    return {
        "episodes": n,
        "success": round(100 * float(ok.mean()), 3),
        "ci_low": round(lo, 3),
        "ci_high": round(hi, 3),
        "mean_steps": round(float(ep.steps.mean()), 3),
        "steps_over_expert": None if over_expert is None else round(over_expert, 4),
        "extra_steps_mean": None if extra is None else round(extra, 3),
        "steps_over_optimal": round(
            float(ep.steps[ok].sum() / max(1, ep.optimal_ref[ok].sum())), 4
        ),
        "failures_recovered": int(ep.failures[ok].sum()),
        "failures_total": int(ep.failures.sum()),
        "disturbances_total": int(ep.disturbances.sum()),
        "shield_interventions": int(interventions),
        "inapplicable": int(ep.inapplicable.sum()),
        "suboptimal_decisions": int(ep.suboptimal.sum()),
        "optimal_decisions_pct": round(100 * (1 - ep.suboptimal.sum() / max(1, decisions)), 4),
        "done_unsolved": int(ep.done_unsolved.sum()),
        "truncated": int(ep.truncated.sum()),
        "seconds": round(ep.seconds, 3),
        "policy_seconds": round(ep.policy_seconds, 3),
        "failing_traces": [
            {
                "episode": r,
                "steps": int(ep.steps[r]),
                "listing": _listing(tr),
            }
            for r, tr in ep.trace.items()
        ],
    }


def _listing(trace: list[tuple[str, bool]], limit: int = 200) -> str:
    """The thesis's listing, clipped to its last ``limit`` lines (where an episode goes wrong
    is usually at its end)."""
    lines = [f"{a};" + ("  // failed!" if f else "") for a, f in trace]
    if len(lines) > limit:
        lines = [f"... {len(lines) - limit} earlier steps", *lines[-limit:]]
    return "\n".join(lines)
