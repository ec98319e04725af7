"""The grid rearrangement's conditions and episode record over the harness's vector loop.

Every planner (a learned one, the optimal expert, a classical replanner) runs through
:func:`run_condition` on the same seeded tasks: the world is
:class:`~neuroplanner.world.rearrange_vector.RearrangeVectorEnv` (registered as
``neuroplanner/RearrangeVector-v0``; its draws are pure functions of the episode seed, so
every planner meets the same failures), driven by
:func:`neuroplanner.world.harness.run_vector`. A condition is the harness's
:class:`~neuroplanner.world.harness.Condition`, built and checked by :func:`grid_condition`; the
records are read back as :class:`Episodes` (arrays over episodes) for :func:`summarize`.

``steps_over_expert`` compares each planner with the expert on the same episodes and draws.
``steps_over_optimal`` is the exact version of the same question: the steps an optimal planner
needs along *this* planner's trajectory (the optimal cost from the start, plus what each
failure and disturbance it met added), so it is 1.0 exactly when every successful primitive
moved the optimal cost-to-go down by one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rearrange.policies import RearrangePolicy
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.world import harness
from neuroplanner.world.rearrange import step_budget
from neuroplanner.world.rearrange_batch import (
    EVAL_SEED,
    ActionBatch,
    StateBatch,
    TaskBatch,
    make_tasks,
    occupancy,
)
from neuroplanner.world.rearrange_batch_expert import batch_optimal_cost
from neuroplanner.world.rearrange_env import check_condition, check_settings
from neuroplanner.world.rearrange_vector import Counts, RearrangeVectorEnv

VECTOR_ID = "neuroplanner/RearrangeVector-v0"


# --- the condition: the harness's, built and checked here -------------------------------------
def grid_condition(
    n_cubes: int,
    grid: int,
    p: float = 0.0,
    q: float = 0.0,
    episodes: int = 1000,
    seed: int = EVAL_SEED,
    task: str = "rearrange",
    max_steps: int | None = None,
) -> harness.Condition:
    """One cell of the table as the harness's condition: N cubes on a G x G grid, failure p,
    disturbance q, ``episodes`` seeded ``seed + i``, the step budget ``max_steps`` (None: 20 N
    + 100) in ``kwargs["budget"]``; the user errors first."""
    check_condition(n_cubes, p, q, episodes)
    check_settings(n_cubes, grid, p, q, max_steps)
    if not 0 <= seed <= 2**63 - 1 - episodes:
        raise NeuroplannerError(
            f"--seed must be in 0..{2**63 - 1 - episodes} (episode i is seeded "
            f"seed + i), got {seed}"
        )
    budget = step_budget(n_cubes) if max_steps is None else max_steps
    kwargs = {"n_cubes": n_cubes, "grid": grid, "p": p, "q": q, "budget": budget, "task": task}
    return harness.Condition(VECTOR_ID, kwargs, tuple(range(seed, seed + episodes)))


def condition_name(cond: harness.Condition) -> str:
    """The condition in a table: ``N=16 G=10 p=0.2 q=0.05`` (``swap p=0.6 q=0.0``)."""
    base = "swap" if cond.task == "swap" else f"N={cond.n_cubes} G={cond.grid}"
    return f"{base} p={cond.p} q={cond.q}"


def condition_row(cond: harness.Condition, planner: str) -> dict[str, Any]:
    """The columns that open every table row of ``planner`` on ``cond`` (a run's, a skipped
    one's, a failed one's alike)."""
    return {
        "planner": planner,
        "condition": condition_name(cond),
        "task": cond.task,
        "n_cubes": cond.n_cubes,
        "grid": cond.grid,
        "p": cond.p,
        "q": cond.q,
        "budget": cond.budget,
    }


# --- the closed loop: the harness's vector loop ------------------------------------------------
@dataclass
class Episodes(Counts):
    """Per-episode outcome arrays of one policy on one condition (index = episode)."""

    seconds: float = 0.0
    policy_seconds: float = 0.0  # of ``seconds``, the time spent inside the policy
    trace: dict[int, list[tuple[str, bool]]] = field(default_factory=dict)


@dataclass
class _Timed:
    """``policy`` with the time spent inside it counted."""

    policy: RearrangePolicy
    seconds: float = 0.0

    @property
    def name(self) -> str:
        return self.policy.name

    def reset_batch(self, tasks: TaskBatch) -> None:
        self.policy.reset_batch(tasks)

    def act_batch(self, states: StateBatch, rows: np.ndarray) -> ActionBatch:
        t0 = time.perf_counter()
        acts = self.policy.act_batch(states, rows)
        self.seconds += time.perf_counter() - t0
        if len(acts.kind) != len(rows):
            raise NeuroplannerError(
                f"{self.policy.name} returned {len(acts.kind)} actions for {len(rows)} rows"
            )
        return acts


def run_condition(
    policy: RearrangePolicy, cond: harness.Condition, traces: int = 3, progress: bool = False
) -> Episodes:
    """Every episode of ``cond`` at once, until Done or the step budget 20 N + 100."""
    k = cond.kwargs
    tasks = make_tasks(k["n_cubes"], k["grid"], len(cond.seeds), cond.seeds[0], k["task"])
    return run_tasks(policy, tasks, k["p"], k["q"], k["budget"], traces, progress)


def run_tasks(
    policy: RearrangePolicy,
    tasks: TaskBatch,
    p: float,
    q: float,
    budget: int,
    traces: int = 3,
    progress: bool = False,
) -> Episodes:
    """``policy`` on ``tasks`` (row ``e`` seeded ``tasks.seeds[e]``) through the harness's
    vector loop, read back as :class:`Episodes`."""
    e, cells = tasks.episodes, tasks.grid**2
    venv = gym.make_vec(
        VECTOR_ID,
        num_envs=e,
        cubes=tasks.n_cubes,
        grid=tasks.grid,
        p=p,
        q=q,
        max_steps=budget,
    )
    assert isinstance(venv, RearrangeVectorEnv)
    timed = _Timed(policy)
    left = [e]

    def done(_row: int) -> None:
        left[0] -= 1
        print(f"\r{policy.name}: {left[0]} live", end="", flush=True)

    t0 = time.perf_counter()
    recs = harness.run_vector(
        venv,
        timed,
        tasks.seeds.tolist(),
        options={"tasks": tasks},
        on_done=done if progress else None,
    )
    seconds = time.perf_counter() - t0
    if progress:
        print()
    out = Episodes.empty(e)
    out.seconds, out.policy_seconds = seconds, timed.seconds
    out.success[:] = [r.success for r in recs]
    out.steps[:] = [r.steps for r in recs]
    held = np.full(e, -1, np.int64)
    start = batch_optimal_cost(tasks.goal, tasks.start, held, occupancy(tasks.start, cells))
    for key, arr in (
        ("failures", out.failures),
        ("disturbances", out.disturbances),
        ("inapplicable", out.inapplicable),
        ("suboptimal", out.suboptimal),
        ("optimal_added", out.optimal_ref),
        ("done_unsolved", out.done_unsolved),
        ("truncated", out.truncated),
    ):
        arr[:] = [r.extras.get(key, 0.0) for r in recs]
    out.optimal_ref += start + 1
    for r in np.flatnonzero(~out.success)[:traces]:
        out.trace[int(r)] = venv.trace(int(r), int(out.steps[r]))
    return out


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
