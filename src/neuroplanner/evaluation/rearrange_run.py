"""``neuroplanner rollout`` for rearrangement planners: one call from the verb's flags.

:func:`~neuroplanner.evaluation.closed_loop.rollout_report` comes here when the run is a
rearrangement model (recognised by its ``config.json`` format; a bare name such as
``rearrange`` means the shipped model) or when ``expert`` is asked for cubes (``--cubes`` or
``--sweep-cubes``). The work is :func:`neuroplanner.evaluation.rearrange.rollout` (one
condition, with the expert on the same episodes) or :func:`~neuroplanner.evaluation.rearrange.
sweep_cubes` (the success-and-latency-against-N plot); ``--gif`` writes episode 0 with
:func:`neuroplanner.world.render.episode_gif`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import check_out_file, no_such_model

if TYPE_CHECKING:
    from neuroplanner.evaluation.closed_loop import RolloutConfig
    from neuroplanner.evaluation.rearrange import Condition

FORMAT = "neuroplanner-rearrange-1"
DEFAULT_CUBES = 4  # a model run without --cubes: the largest N it was trained on
DEFAULT_SEED = 10_000  # RolloutConfig.seed's default: then the harness's own EVAL_SEED is used


def model_dir(run: str | Path) -> Path | None:
    """The rearrangement model directory ``run`` names, or None when it names none (a swap
    run, a checkpoint, a missing path). A bare name resolves to the shipped model, as
    ``load_planner`` names do."""
    from neuroplanner.training.checkpoint import shipped

    path = Path(run)
    if not path.exists() and len(path.parts) == 1:
        path = shipped(path.name)
    cfg = path / "config.json"
    if not cfg.is_file():
        return None
    try:
        meta = json.loads(cfg.read_text())
    except (OSError, ValueError):
        return None
    return path if isinstance(meta, dict) and meta.get("format") == FORMAT else None


def wants_rearrange(run: str, cfg: RolloutConfig) -> bool:
    """Whether ``run`` with ``cfg`` is a rearrangement rollout; a rearrangement flag on a swap
    run is a user error."""
    if run == "expert":
        return cfg.cubes is not None or cfg.sweep_cubes
    if model_dir(run) is not None:
        return True
    for on, flag in (
        (cfg.cubes is not None, "--cubes"),
        (cfg.sweep_cubes, "--sweep-cubes"),
        (cfg.disturb != 0.0, "--disturb"),
    ):
        if on and not _names_something(run):
            raise no_such_model(run)
        if on:
            raise NeuroplannerError(
                f"{flag} needs a rearrangement model (such as models/rearrange) or 'expert'; "
                f"{run} is a swap planner"
            )
    return False


def _names_something(run: str) -> bool:
    """Whether ``run`` is a path here or a shipped model's bare name."""
    from neuroplanner.training.checkpoint import shipped

    return os.path.lexists(run) or (len(Path(run).parts) == 1 and shipped(run).exists())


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


def _check(cfg: RolloutConfig) -> None:
    from neuroplanner.evaluation.closed_loop import RolloutConfig

    if cfg.budget != RolloutConfig.budget:  # the harness's budget is the issue's, per N
        raise NeuroplannerError(
            f"--budget {cfg.budget} is for the swap task; a rearrangement episode's step "
            "budget is 20·N + 100"
        )
    for on, flag in (
        (cfg.stress is not None, "--stress"),
        (cfg.script is not None, "--script"),
        (cfg.sweep, "--sweep"),
        (bool(cfg.baseline), "--baseline"),
        (cfg.world != "grid", "--world"),
    ):
        if on:
            raise NeuroplannerError(
                f"{flag} is for the swap task; a rearrangement rollout takes --cubes, --grid, "
                "--p, --disturb, --episodes and --sweep-cubes"
            )


def condition(cfg: RolloutConfig) -> Condition:
    """The harness condition of ``cfg`` (its checks give the user errors: p, q, N, G)."""
    from neuroplanner.evaluation.rearrange import EVAL_SEED, Condition

    seed = EVAL_SEED if cfg.seed == DEFAULT_SEED else cfg.seed
    n = DEFAULT_CUBES if cfg.cubes is None else cfg.cubes
    return Condition(n, cfg.grid, cfg.p, cfg.disturb, cfg.episodes, seed)


def rearrange_closed_loop(
    run: str, cfg: RolloutConfig, *, gif: Path | None = None, plot: Path | None = None
) -> RearrangeReport:
    """One condition through :func:`~neuroplanner.evaluation.rearrange.rollout`, or the sweep
    over N; optionally episode 0 as a GIF."""
    from neuroplanner.evaluation import rearrange as R

    if cfg.world != "grid":  # the simulated Panda: evaluation/panda.py runs it
        from neuroplanner.evaluation.panda import panda_rearrange_rollout

        return RearrangeReport(panda_rearrange_rollout(run, cfg))
    _check(cfg)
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
            R.sweep_cubes(name, plot, p=cfg.p, q=cfg.disturb, episodes=cfg.episodes)
        )
        report.written.append(f"wrote {plot}")
    else:
        report = RearrangeReport(R.rollout(name, cond, traces=cfg.traces))
    if gif is not None:
        frames = write_episode_gif(name, cond, gif)
        report.written.append(f"wrote {gif} ({frames} frames)")
    return report


def write_episode_gif(run: str, cond: Condition, path: Path) -> int:
    """Episode 0 of ``cond`` (seeded ``cond.seed``) in the gymnasium world, drawn with every
    cube labelled, goals outlined, the buffer and a caption per step; the frame count."""
    from neuroplanner.evaluation.rearrange import load_policy
    from neuroplanner.world.rearrange_env import ExpertPolicy, RearrangeEnv, run_episode
    from neuroplanner.world.render import episode_gif

    env = RearrangeEnv(
        cubes=cond.n_cubes, grid=cond.grid, p=cond.p, q=cond.q, max_steps=cond.budget
    )
    pol, planner = load_policy(run)
    step = ExpertPolicy(env.domain) if planner is None else pol.bound(env.domain)  # type: ignore[attr-defined]
    ep = run_episode(step, env, seed=cond.seed)
    episode_gif(path, env.domain, ep.task, ep.states, ep.actions, ep.failed, ep.disturbed)
    return len(ep.states)
