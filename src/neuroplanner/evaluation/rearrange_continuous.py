"""Closed-loop evaluation in the continuous domain: the scalar reference loop, per episode.

The batched harness (:mod:`neuroplanner.evaluation.rearrange`) holds cells as integers, so it
is grid-only. Here every episode runs through the Gymnasium environment itself
(:func:`~neuroplanner.world.rearrange_env.run_episode` on ``RearrangeEnv(continuous=True)``):
episode ``e`` of a condition is seeded ``seed + e``, which fixes its task and its three draw
streams (failures, drop points, disturbances), so the planner and the expert meet the same
failure draws; ``steps_over_expert`` compares them on the episodes both finish. A cube counts
as on its goal within ``TOLERANCE`` = 1/4 cell width (Chebyshev), the world's success test.

Every decision is also checked against :func:`~neuroplanner.world.rearrange.is_optimal`
(the continuous expert's rule, whose plans there are not proved optimal): the share of
decisions the expert's rule accepts. Conditions run in worker processes (``workers``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.online.loop import Episode, run_episode
from neuroplanner.world.domain import Action, Primitive, State, Task
from neuroplanner.world.harness import Condition
from neuroplanner.world.policy import Policy
from neuroplanner.world.rearrange import is_optimal, step_budget
from neuroplanner.world.rearrange_env import ENV_ID, ExpertPolicy, RearrangeEnv, check_condition

if TYPE_CHECKING:
    from neuroplanner.evaluation.rearrange.entry import RearrangeReport
    from neuroplanner.evaluation.rollout_configs import ContinuousRollout

EVAL_SEED = 8_000_000  # episode e of a condition is seeded EVAL_SEED + e (training seeds < 2**63
# are drawn from generators, never small consecutive integers like these)
SIZES = (2, 4, 8, 16)
TABLE_P = (0.2, 0.45)
TABLE_Q = (0.0, 0.05)


def continuous_condition(  # a builder of the one Condition type, the harness's
    n_cubes: int,
    grid: int = 10,
    p: float = 0.0,
    q: float = 0.0,
    episodes: int = 1000,
    seed: int = EVAL_SEED,
) -> Condition:
    """One continuous condition as the harness's: ``RearrangeEnv(continuous=True)`` of N
    cubes, cell width 1/G, failure p, disturbance q, the step budget 20 N + 100, ``episodes``
    seeded ``seed + i``; the user errors first."""
    check_condition(n_cubes, p, q, episodes)
    kwargs = {
        "cubes": n_cubes,
        "grid": grid,
        "p": p,
        "q": q,
        "continuous": True,
        "max_steps": step_budget(n_cubes),
    }
    return Condition(ENV_ID, kwargs, tuple(range(seed, seed + episodes)))


def condition_name(cond: Condition) -> str:
    """The condition in a table: ``continuous N=4 G=10 p=0.2 q=0.0``."""
    return f"continuous N={cond.cubes} G={cond.grid} p={cond.p} q={cond.q}"


def _env(cond: Condition) -> RearrangeEnv:
    return RearrangeEnv(**cond.kwargs)


@dataclass
class CEpisodes:
    """Per-episode outcomes of one policy on one condition (index = episode)."""

    success: np.ndarray
    steps: np.ndarray
    failures: np.ndarray
    disturbances: np.ndarray
    inapplicable: np.ndarray
    suboptimal: np.ndarray
    done_unsolved: np.ndarray
    truncated: np.ndarray
    seconds: float
    traces: dict[int, tuple[int, str]]


BLOCK_ONLY = ":block-only"  # run suffix: the planner without the lattice (the buffer's block)


def make_policy(run: str, grid: int, any_design: bool = False) -> Policy[Task, State, Action]:
    """``"expert"`` or a continuous model directory (a bare name: the shipped model). For the
    comparison table, ``any_design`` also takes a grid model (its one "same place" test at a
    cell width, candidates at the buffer's block), and ``PATH:block-only`` is the continuous
    model with the buffer's 25 points as its only parking candidates (no lattice)."""
    from neuroplanner.world.domain import Domain

    if run == "expert":
        return ExpertPolicy(Domain(grid, continuous=True))
    from neuroplanner.online.rearrange import load_rearrange_planner

    block_only = run.endswith(BLOCK_ONLY)
    path = run[: -len(BLOCK_ONLY)] if block_only else run
    planner = load_rearrange_planner(path, grid=grid, continuous=True)
    if planner.cfast is None and not any_design:
        raise NeuroplannerError(
            f"{run} is a grid model; the continuous domain takes models/rearrange-continuous"
        )
    return _BlockOnly(planner) if block_only else planner


@dataclass
class _BlockOnly:
    """A continuous planner whose parking candidates are the buffer's block only."""

    planner: Any
    name: str = "block-only"

    def reset(self, task: Task) -> None:
        from neuroplanner.data.rearrange_continuous import cspec_of

        self.planner.reset(task)
        self.planner.spec = cspec_of(self.planner.domain, task, np.zeros((0, 2)))

    def act(self, state: State) -> Action:
        return self.planner.act(state)


def run_condition(
    policy: Policy[Task, State, Action], cond: Condition, check: bool = True, traces: int = 3
) -> CEpisodes:
    """Every episode of ``cond`` through the environment (episode e seeded ``cond.seed + e``);
    ``check`` counts the decisions the expert's rule does not accept."""
    env = _env(cond)
    e = cond.episodes
    z = lambda: np.zeros(e, np.int64)  # noqa: E731
    out = CEpisodes(np.zeros(e, bool), z(), z(), z(), z(), z(), z(), np.zeros(e, bool), 0.0, {})
    t0 = time.perf_counter()
    for k in range(e):
        ep = run_episode(policy, env, seed=cond.seed + k)
        out.success[k] = ep.success
        out.steps[k] = ep.steps
        out.failures[k] = ep.failures
        out.disturbances[k] = sum(d is not None for d in ep.disturbed)
        out.inapplicable[k] = ep.inapplicable
        last = ep.actions[-1]
        ended_done = last.kind is Primitive.DONE
        out.done_unsolved[k] = ended_done and not ep.success
        out.truncated[k] = not ended_done
        if check:
            out.suboptimal[k] = _suboptimal(env, ep)
        if not ep.success and len(out.traces) < traces:
            out.traces[k] = (ep.steps, _listing(ep))
    out.seconds = time.perf_counter() - t0
    return out


def _suboptimal(env: RearrangeEnv, ep: Episode) -> int:
    return sum(
        not is_optimal(env.domain, ep.task, s, a)
        for s, a in zip(ep.states, ep.actions, strict=False)
    )


def _listing(ep: Episode, limit: int = 60) -> str:
    lines = [
        f"{a};" + ("  // failed!" if f else "") for a, f in zip(ep.actions, ep.failed, strict=True)
    ]
    if len(lines) > limit:
        lines = [f"... {len(lines) - limit} earlier steps", *lines[-limit:]]
    return "\n".join(lines)


def summarize(ep: CEpisodes, expert: CEpisodes | None = None) -> dict[str, Any]:
    """The rollout record (keys as the grid harness's where they mean the same)."""
    n = len(ep.success)
    lo, hi = wilson(int(ep.success.sum()), n)
    over = extra = None
    if expert is not None:
        both = ep.success & expert.success
        over = round(float(ep.steps[both].sum() / max(1, expert.steps[both].sum())), 4)
        extra = round(float((ep.steps[both] - expert.steps[both]).mean()), 3) if both.any() else 0.0
    decisions = int(ep.steps.sum())
    return {
        "episodes": n,
        "success": round(100 * float(ep.success.mean()), 3),
        "ci_low": round(lo, 3),
        "ci_high": round(hi, 3),
        "mean_steps": round(float(ep.steps.mean()), 3),
        "steps_over_expert": over,
        "extra_steps_mean": extra,
        "failures_total": int(ep.failures.sum()),
        "failures_recovered": int(ep.failures[ep.success].sum()),
        "disturbances_total": int(ep.disturbances.sum()),
        "inapplicable": int(ep.inapplicable.sum()),
        "suboptimal_decisions": int(ep.suboptimal.sum()),
        "expert_rule_decisions_pct": round(100 * (1 - ep.suboptimal.sum() / max(1, decisions)), 4),
        "done_unsolved": int(ep.done_unsolved.sum()),
        "truncated": int(ep.truncated.sum()),
        "seconds": round(ep.seconds, 3),
        "failing_traces": [
            {"episode": k, "steps": s, "listing": t} for k, (s, t) in ep.traces.items()
        ],
    }


def rollout(
    run: str, cond: Condition, traces: int = 3, check: bool = True, any_design: bool = False
) -> dict[str, Any]:
    """One condition's record for ``run`` with the expert on the same episodes and draws
    (``any_design``: see :func:`make_policy`)."""
    ex = run_condition(make_policy("expert", cond.grid), cond, check=check, traces=0)
    ep = (
        ex
        if run == "expert"
        else run_condition(make_policy(run, cond.grid, any_design), cond, check, traces)
    )
    return {
        "planner": run,
        "condition": condition_name(cond),
        "domain": "continuous",
        "n_cubes": cond.cubes,
        "grid": cond.grid,
        "p": cond.p,
        "q": cond.q,
        "episodes": cond.episodes,
        "seed": cond.seed,
        "budget": cond.max_steps,
        "expert_success": round(100 * float(ex.success.mean()), 3),
        "expert_mean_steps": round(float(ex.steps.mean()), 3),
        **summarize(ep, ex),
    }


def _rollout_job(args: tuple[str, Condition, bool, bool]) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    run, cond, check, any_design = args
    return rollout(run, cond, check=check, any_design=any_design)


def table(
    run: str,
    sizes: Sequence[int] = SIZES,
    ps: Sequence[float] = TABLE_P,
    qs: Sequence[float] = TABLE_Q,
    episodes: int = 1000,
    grid: int = 10,
    workers: int = 1,
    check: bool = True,
    any_design: bool = False,
) -> list[dict[str, Any]]:
    """Every (N, p, q) condition's record, in worker processes when ``workers`` > 1."""
    conds = [continuous_condition(n, grid, p, q, episodes) for n in sizes for p in ps for q in qs]
    jobs = [(run, c, check, any_design) for c in conds]
    if workers <= 1:
        return [_rollout_job(j) for j in jobs]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_rollout_job, jobs))


def table_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """One line per condition: success (95 % Wilson bounds), steps / expert, and the rest."""
    head = (
        "| planner | N, G | p | q | episodes | success % | 95 % CI | steps / expert "
        "| expert success % | expert-rule decisions % | failures met | disturbances met "
        "| inapplicable | Done unsolved | truncated | mean steps (expert) |"
    )
    lines = [head, "|" + "---|" * 16]
    for r in rows:
        lines.append(
            f"| {r['planner']} | {r['n_cubes']}, {r['grid']} | {r['p']} | {r['q']} | "
            f"{r['episodes']} | {r['success']} | {r['ci_low']}–{r['ci_high']} | "
            f"{r['steps_over_expert']} | "
            f"{r['expert_success']} | {r['expert_rule_decisions_pct']} | "
            f"{r['failures_total']:,} | {r['disturbances_total']:,} | {r['inapplicable']} | "
            f"{r['done_unsolved']} | {r['truncated']} | "
            f"{r['mean_steps']} ({r['expert_mean_steps']}) |"
        )
    return "\n".join(lines)


# --- the rollout verb ------------------------------------------------------------------------
def is_continuous_model(run: str) -> bool:
    """Whether ``run`` names a continuous-design rearrangement model directory."""
    from neuroplanner.evaluation.rearrange.entry import model_dir
    from neuroplanner.training.checkpoint import read_header

    path = model_dir(run)
    if path is None:
        return False
    meta = read_header(path / "weights.safetensors")
    if meta is None:  # format 1: the design is in config.json
        import json

        meta = json.loads((path / "config.json").read_text())
    return bool(meta.get("model", {}).get("design") == "continuous")


def closed_loop(
    run: str, cfg: ContinuousRollout, *, gif: Path | None = None, plot: Path | None = None
) -> RearrangeReport:
    """``neuroplanner rollout RUN --continuous``: one continuous condition from the verb's
    flags (``--cubes``, ``--grid`` for the cell width, ``--p``, ``--disturb``, ``--episodes``,
    ``--seed``), with the expert on the same episodes; ``--gif`` writes episode 0."""
    from neuroplanner.evaluation.rearrange.entry import RearrangeReport
    from neuroplanner.io import check_out_file

    if plot is not None:
        raise NeuroplannerError(
            "--plot is not for the continuous domain; a continuous rollout takes --cubes, "
            "--grid, --p, --disturb, --episodes, --seed and --gif"
        )
    if cfg.traces < 0:
        raise NeuroplannerError(f"--traces must be at least 0, got {cfg.traces}")
    if run != "expert" and not is_continuous_model(run):
        raise NeuroplannerError(
            "--world rearrange-continuous needs a continuous model "
            f"(models/rearrange-continuous) or 'expert', not {run}"
        )
    if gif is not None:
        check_out_file(gif, "--gif")
    cond = continuous_condition(cfg.cubes, cfg.grid, cfg.p, cfg.disturb, cfg.episodes, cfg.seed)
    report = RearrangeReport(rollout(run, cond, traces=cfg.traces))
    if gif is not None:
        from neuroplanner.world.render import episode_gif

        env = _env(cond)
        ep = run_episode(make_policy(run, cond.grid), env, seed=cond.seed)
        episode_gif(gif, env.domain, ep.task, ep.states, ep.actions, ep.failed, ep.disturbed)
        report.written.append(f"wrote {gif} ({len(ep.states)} frames)")
    return report


def latency(
    run: str, sizes: Sequence[int] = SIZES, decisions: int = 200, runs: int = 5, grid: int = 10
) -> list[dict[str, Any]]:
    """Batch-1 decision time of ``run`` (``reset`` not timed) on the states of expert episodes
    with failures (p 0.2): per N the median and min-max over ``runs`` of the mean over the same
    ``decisions`` decisions."""
    from neuroplanner.world.domain import Domain

    rows = []
    for n in sizes:
        env = _env(continuous_condition(n, grid, 0.2))
        rows_st: list[tuple[Task, State]] = []
        seed = 0
        while len(rows_st) < decisions:
            ep = run_episode(ExpertPolicy(Domain(grid, continuous=True)), env, seed=seed)
            rows_st += [(ep.task, s) for s in ep.states[:-1]]
            seed += 1
        rows_st = rows_st[:decisions]
        pol = make_policy(run, grid)
        means = []
        for _ in range(runs):
            total = 0.0
            for task, st in rows_st:
                pol.reset(task)
                t0 = time.perf_counter()
                pol.act(st)
                total += time.perf_counter() - t0
            means.append(1e3 * total / decisions)
        rows.append(
            {
                "planner": run,
                "n_cubes": n,
                "grid": grid,
                "ms_median": round(float(np.median(means)), 4),
                "ms_min_max": [round(min(means), 4), round(max(means), 4)],
                "decisions_x_runs": f"{decisions} x {runs}",
            }
        )
    return rows


def done_scan(
    run: str, n_cubes: int, states: int, grid: int = 10, seed: int = 0, check: bool = True
) -> dict[str, Any]:
    """One decision per uniformly random legal continuous state (a random task each; a cube
    held with probability 1/2): how often ``run`` says ``Done`` on an unsolved table, how many
    decisions are inapplicable, and (``check``) how many the expert's rule accepts."""
    from neuroplanner.world.domain import Domain
    from neuroplanner.world.rearrange import random_state, random_task, solved

    d = Domain(grid, continuous=True)
    pol = make_policy(run, grid)
    rng = np.random.default_rng(seed)
    unsolved = done_bad = inapplicable = accepted = 0
    t0 = time.perf_counter()
    for _ in range(states):
        task = random_task(d, n_cubes, rng)
        st = random_state(d, n_cubes, rng)
        pol.reset(task)
        a = pol.act(st)
        bad = not solved(d, task, st)
        unsolved += bad
        done_bad += bad and a.kind is Primitive.DONE
        inapplicable += a.kind is not Primitive.DONE and not d.applicable(st, a)
        accepted += check and is_optimal(d, task, st, a)
    return {
        "planner": run,
        "n_cubes": n_cubes,
        "grid": grid,
        "states": states,
        "unsolved": unsolved,
        "done_unsolved": done_bad,
        "inapplicable": inapplicable,
        "expert_rule_pct": round(100 * accepted / states, 4) if check else None,
        "seconds": round(time.perf_counter() - t0, 1),
    }
