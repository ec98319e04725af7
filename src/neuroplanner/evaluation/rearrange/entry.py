"""What ``neuroplanner rollout`` calls for a grid rearrangement: a run as a harness policy,
one condition's record, the sweep over N, the report.

:func:`~neuroplanner.evaluation.worlds.rollout` comes here for the ``rearrange`` world (a
rearrangement model, recognised by its checkpoint header, or ``expert`` asked for cubes),
with a :class:`~neuroplanner.evaluation.rollout_configs.RearrangeRollout`:
:func:`rearrange_closed_loop` runs :func:`rollout` (one condition, with the expert on the same
episodes) or :func:`sweep_cubes` (the success-and-latency-against-N plot); ``--gif`` writes
episode 0 with :func:`neuroplanner.world.render.episode_gif`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.rearrange.loop import (
    condition_name,
    grid_condition,
    run_condition,
    summarize,
)
from neuroplanner.evaluation.rearrange.policies import ExpertPolicy, PlannerPolicy, RearrangePolicy
from neuroplanner.evaluation.rearrange.scan import latency_sweep, sweep_plot
from neuroplanner.evaluation.rearrange.table import SEEN, UNSEEN
from neuroplanner.io import check_out_file
from neuroplanner.world.harness import Condition as HarnessCondition
from neuroplanner.world.rearrange_env import ExpertPolicy as ExpertStep

if TYPE_CHECKING:
    from neuroplanner.evaluation.rollout_configs import RearrangeRollout


# --- entry points for the CLI ------------------------------------------------------------------
def harness_policy(run: str) -> tuple[RearrangePolicy, Any]:
    """``"expert"`` or a learned planner's model directory, as a harness policy (and the
    planner object, None for the expert)."""
    if run == "expert":
        return ExpertPolicy(), None
    try:
        from neuroplanner.online.rearrange import load_rearrange_planner
    except ImportError:
        raise NeuroplannerError(
            "this install has no learned rearrangement planner: use 'expert'"
        ) from None
    planner = load_rearrange_planner(run)
    return PlannerPolicy(planner, str(run)), planner


def rollout(run: str, cond: HarnessCondition, traces: int = 3) -> dict:
    """``neuroplanner rollout RUN --cubes N --grid G --p P --disturb Q``: the record of one
    condition, with the expert on the same episodes for ``steps_over_expert``."""
    pol, _ = harness_policy(run)
    ex = run_condition(ExpertPolicy(), cond, traces=0)
    ep = ex if run == "expert" else run_condition(pol, cond, traces)
    return {
        "planner": run,
        "condition": condition_name(cond),
        "n_cubes": cond.n_cubes,
        "grid": cond.grid,
        "p": cond.p,
        "q": cond.q,
        "budget": cond.budget,
        "seed": cond.seed,
        **summarize(ep, ex),
    }


def sweep_cubes(
    run: str,
    path: str | object,
    sizes: Sequence[tuple[int, int]] = SEEN + UNSEEN,
    p: float = 0.45,
    q: float = 0.05,
    episodes: int = 1000,
    replan: Sequence[dict] = (),
    latency_sizes: Sequence[int] = (2, 4, 8, 16, 32, 64, 128),
) -> dict:
    """``--sweep-cubes``: success against N at (p, q) and batch-1 latency against N, beside
    the replanners' rows ``replan`` (bench/bench_replan_rearrange.py's ``measure``), as a PNG."""
    pol, planner = harness_policy(run)
    rows = [
        {"planner": run, **rollout(run, grid_condition(n, g, p, q, episodes)), "task": "rearrange"}
        for n, g in sizes
    ]
    make = ExpertStep if planner is None else pol.bound  # type: ignore[attr-defined]
    latency = [*latency_sweep(run, make, latency_sizes), *replan]
    sweep_plot(rows, latency, path, p, q, sizes)
    return {"rows": rows, "latency": latency}


# --- the rollout verb's report -------------------------------------------------------------
def model_dir(run: str | Path) -> Path | None:
    """The rearrangement model directory ``run`` names, or None when it names none (a swap
    run, a checkpoint, a missing path); a bare name is the shipped model."""
    from neuroplanner.training.checkpoint import family, locate

    path = locate(run)
    return path if path.is_dir() and family(path) == "rearrange" else None


@dataclass
class RearrangeReport:
    """The record of one condition (or, with ``--sweep-cubes``, the sweep's rows and latency)
    and the files written; renders as JSON or a table."""

    record: dict[str, Any]
    written: list[str] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(self.record, indent=2)

    def text(self) -> str:
        rows = self.record.get("rows", [self.record])
        head = "| planner | condition | episodes | success % | 95 % CI | steps/expert | failures |"
        lines = [head, "|---|---|---|---|---|---|---|"]
        for r in rows:
            over = "-" if r["steps_over_expert"] is None else f"{r['steps_over_expert']:.3f}"
            lines.append(
                f"| {r['planner']} | {r['condition']} | {r['episodes']} | {r['success']} | "
                f"{r['ci_low']}-{r['ci_high']} | {over} | {r['failures_total']} |"
            )
        for r in rows:
            for tr in r["failing_traces"]:
                listing = tr["listing"].splitlines()[-20:]
                lines.append(
                    f"\n{r['planner']} / {r['condition']}: failed episode {tr['episode']} "
                    f"({tr['steps']} steps, last {len(listing)})\n" + "\n".join(listing)
                )
        return "\n".join(lines)


def condition(cfg: RearrangeRollout) -> HarnessCondition:
    """The harness condition of ``cfg`` (its checks give the user errors: p, q, N, G, the
    budget)."""
    return grid_condition(
        cfg.cubes, cfg.grid, cfg.p, cfg.disturb, cfg.episodes, cfg.seed, max_steps=cfg.budget
    )


def rearrange_closed_loop(
    run: str, cfg: RearrangeRollout, *, gif: Path | None = None, plot: Path | None = None
) -> RearrangeReport:
    """One condition through :func:`rollout`, or the sweep over N; optionally episode 0 as a
    GIF."""
    if cfg.traces < 0:
        raise NeuroplannerError(f"--traces must be at least 0, got {cfg.traces}")
    cond = condition(cfg)
    if plot is not None and not cfg.sweep_cubes:
        raise NeuroplannerError("--plot goes with --sweep-cubes (success and latency against N)")
    if cfg.sweep_cubes and plot is None:
        raise NeuroplannerError("--sweep-cubes writes a plot: give --plot out.png")
    for path, flag in ((gif, "--gif"), (plot, "--plot")):
        if path is not None:  # before the work, not after it
            check_out_file(path, flag)
    name = run  # the loader resolves a bare name itself; the record keeps what the user typed
    if cfg.sweep_cubes:
        assert plot is not None
        report = RearrangeReport(
            sweep_cubes(name, plot, p=cfg.p, q=cfg.disturb, episodes=cfg.episodes)
        )
        report.written.append(f"wrote {plot}")
    else:
        report = RearrangeReport(rollout(name, cond, traces=cfg.traces))
    if gif is not None:
        frames = write_episode_gif(name, cond, gif)
        report.written.append(f"wrote {gif} ({frames} frames)")
    return report


def write_episode_gif(run: str, cond: HarnessCondition, path: Path) -> int:
    """Episode 0 of ``cond`` (seeded ``cond.seed``) in the gymnasium world, drawn with every
    cube labelled, goals outlined, the buffer and a caption per step; the frame count."""
    from neuroplanner.online.loop import run_episode
    from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv
    from neuroplanner.world.render import episode_gif

    env = RearrangeEnv(
        cubes=cond.n_cubes, grid=cond.grid, p=cond.p, q=cond.q, max_steps=cond.budget
    )
    pol, planner = harness_policy(run)
    step = ExpertPolicy(env.domain) if planner is None else pol.bound(env.domain)  # type: ignore[attr-defined]
    ep = run_episode(step, env, seed=cond.seed)
    episode_gif(path, env.domain, ep.task, ep.states, ep.actions, ep.failed, ep.disturbed)
    return len(ep.states)
