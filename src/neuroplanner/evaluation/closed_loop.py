"""Closed-loop experiments as one call: every condition x every policy through the harness.

``neuroplanner rollout`` and ``reproduce`` both come here: :func:`closed_loop` builds the
failure conditions of a :class:`RolloutConfig` (one p, a script, a p sweep, stress patterns),
the policies (the trained planner, and the expert / pyperplan baselines beside it), runs each
pair on the same seeds with :func:`neuroplanner.evaluation.rollout.run_episodes`, and returns a
:class:`ClosedLoopReport` that renders the table, the failing traces or JSON; optionally it
writes episode 0 as a GIF and the success-against-p plot.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import check_out_file
from neuroplanner.world.domain import FailureModel, parse_script
from neuroplanner.world.policy import interventions

if TYPE_CHECKING:
    from neuroplanner.evaluation.policies import SwapPolicy
    from neuroplanner.evaluation.rollout import EpisodeRecord
    from neuroplanner.world.encoding import Encoding

BASELINES = ("expert", "pyperplan")
SWEEP_BUDGETS = (30, 100)


@dataclass(frozen=True)
class RolloutConfig:
    """The swap world's closed-loop rollouts (the abstract grid or a Panda swap world); every
    field is a ``neuroplanner rollout`` flag (the other worlds' configs:
    :mod:`neuroplanner.evaluation.worlds`)."""

    episodes: int = 1000
    """episodes per condition"""
    p: float = 0.2
    """failure probability per primitive attempt"""
    budget: int = 1000
    """step budget per episode"""
    script: str | None = None
    """failure script by attempt: F fails, S or . succeeds (then --p)"""
    stress: str | None = None
    """a named stress pattern, 'all' of them, or 'suite' (see the README for the list)"""
    sweep: bool = False
    """sweep p over 0, 0.1, 0.2, 0.3, 0.45, 0.6 (budgets 30, 100, --budget)"""
    shield: bool = True
    """the safety shield, which masks inapplicable choices (--no-shield: the raw network)"""
    seed: int = 10_000
    """seed of episode 0 (episode i is seeded seed + i)"""
    baseline: tuple[str, ...] = ()
    """comma list of baselines to run beside it: expert, pyperplan"""
    baseline_episodes: int = 20
    """episodes for the slow pyperplan baseline"""
    traces: int = 2
    """print this many failing traces"""
    world: str = "grid"
    """grid (the abstract table) or panda, panda-obstacles, ... (a simulated Franka Panda;
    needs pybullet: pip install 'neuroplanner[sim]'), see evaluation/panda.py"""

    def validate(self) -> None:
        if self.episodes < 1 or self.budget < 1:
            raise NeuroplannerError("episodes and budget must be at least 1")
        from neuroplanner.limits import check_episodes

        check_episodes(self.episodes)  # before the seed range, which depends on it
        if self.baseline:
            check_episodes(self.baseline_episodes, "--baseline-episodes")
        if self.traces < 0:
            raise NeuroplannerError(f"--traces must be at least 0, got {self.traces}")
        if not 0 <= self.seed <= 2**32 - 1 - self.episodes:
            raise NeuroplannerError(
                f"seed must be in 0..{2**32 - 1 - self.episodes} (episode i is seeded seed + i), "
                f"got {self.seed}"
            )
        unknown = set(self.baseline) - set(BASELINES)
        if unknown:
            raise NeuroplannerError(
                f"unknown baseline {sorted(unknown)[0]!r}: use {', '.join(BASELINES)}"
            )

    @property
    def budgets(self) -> tuple[int, ...]:
        """The budgets success is also counted within (a sweep only)."""
        return tuple(sorted({*SWEEP_BUDGETS, self.budget})) if self.sweep else ()


@dataclass(frozen=True)
class Condition:
    """One failure condition: its name in tables, its p, and the failure model."""

    name: str
    p: float
    failures: FailureModel


@dataclass
class ClosedLoopReport:
    """Per (condition, policy) one row of :func:`summarize_rollouts` plus its names; or, for the
    stress suite, the suite's summary. ``written`` lists the files that were written."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    budgets: tuple[int, ...] = ()
    suite: dict[str, Any] | None = None
    written: list[str] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(self.suite if self.suite is not None else self.rows, indent=2)

    def text(self) -> str:
        """The table and the failing traces (or the suite's one line)."""
        if self.suite is not None:
            s = self.suite
            return (
                f"stress suite: {s['episodes']} episodes, success {s['success']} %, "
                f"worst {s['worst']} at {s['worst_success']} %"
            )
        parts = [format_table(self.rows, self.budgets).rstrip("\n")]
        for r in self.rows:
            for tr in r["failing_traces"]:
                parts.append(
                    f"\n{r['planner']} / {r['condition']}: failed episode {tr['episode']} "
                    f"({tr['steps']} steps)\n{_clip(tr['listing'])}"
                )
        return "\n".join(parts)


def conditions(cfg: RolloutConfig) -> list[Condition]:
    """The failure conditions ``cfg`` asks for."""
    from neuroplanner.evaluation.rollout import STRESS, SWEEP_P

    if cfg.stress is not None:
        if cfg.stress == "all":
            return [Condition(k, 0.0, v) for k, v in STRESS.items()]
        if cfg.stress not in STRESS:
            raise NeuroplannerError(
                f"unknown stress {cfg.stress!r}: use all, suite or {list(STRESS)}"
            )
        return [Condition(cfg.stress, 0.0, STRESS[cfg.stress])]
    if cfg.sweep:
        return [Condition(f"p={p}", p, FailureModel(p)) for p in SWEEP_P]
    script = parse_script(cfg.script) if cfg.script else None
    name = f"script {cfg.script}, then p={cfg.p}" if script else f"p={cfg.p}"
    return [Condition(name, cfg.p, FailureModel(cfg.p, script=script))]


def policies(run: str, cfg: RolloutConfig) -> tuple[list[tuple[SwapPolicy, int]], Encoding]:
    """The planner of ``run`` (or, for ``run == "expert"``, the expert alone) and the baselines,
    each with its number of episodes; and the encoding they share."""
    from neuroplanner.evaluation.policies import NetworkPolicy, PerRow, expert_policy
    from neuroplanner.online.planner import load_planner
    from neuroplanner.world.domain import Domain
    from neuroplanner.world.encoding import Encoding

    out: list[tuple[SwapPolicy, int]] = []
    if run == "expert":
        enc = Encoding(Domain())
    else:
        planner = load_planner(run, shield=cfg.shield, batch=cfg.episodes)
        enc = planner.encoding
        path = Path(run)
        name = path.name if path.is_dir() or not path.exists() else path.parent.name
        out.append((NetworkPolicy(planner, name + ("+shield" if cfg.shield else "")), cfg.episodes))
    if run == "expert" or "expert" in cfg.baseline:
        out.append((expert_policy(enc), cfg.episodes))
    if "pyperplan" in cfg.baseline:
        from neuroplanner.baselines.replan import ReplanPolicy

        rp = ReplanPolicy(enc.domain)
        out.append((PerRow(rp.name, rp.decide, rp.reset, enc), cfg.baseline_episodes))
    return out, enc


def closed_loop(
    run: str,
    cfg: RolloutConfig,
    *,
    gif: Path | None = None,
    plot: Path | None = None,
    progress: bool = False,
) -> ClosedLoopReport:
    """Run every condition of ``cfg`` for every policy (see the module docstring). The swap
    task only (:func:`neuroplanner.evaluation.worlds.rollout` sends every other world to its
    own runner).

    ``gif``: episode 0 of the first policy and condition as an animated GIF; ``plot`` (with a
    sweep): success against p.
    """
    from neuroplanner.evaluation.rollout import run_episodes, stress_suite, summarize_rollouts

    cfg.validate()
    for path, flag in ((gif, "--gif"), (plot, "--plot")):
        if path is not None:  # before the work, not after it
            check_out_file(path, flag)
    if cfg.stress == "suite":
        if run == "expert":
            raise NeuroplannerError("--stress suite scores a trained planner, not the expert")
        return ClosedLoopReport(suite=stress_suite(run, episodes=cfg.episodes))
    from neuroplanner.evaluation.panda_worlds import world_factory

    make_env = world_factory(cfg.world)
    conds = conditions(cfg)
    pols, enc = policies(run, cfg)
    report = ClosedLoopReport(budgets=cfg.budgets)
    for ci, cond in enumerate(conds):
        for pi, (pol, n) in enumerate(pols):
            recs = run_episodes(
                pol,
                n,
                cond.failures,
                cfg.budget,
                cfg.seed,
                enc.domain.grid,
                enc.domain.continuous,
                progress=progress,
                make_env=make_env,
            )
            s = summarize_rollouts(recs, interventions(pol), report.budgets, cfg.traces)
            name = cond.name if cfg.world == "grid" else f"{cond.name} {cfg.world}"
            report.rows.append({"planner": pol.name, "condition": name, "p": cond.p, **s})
            if gif is not None and ci == 0 and pi == 0 and make_env is not None:
                from neuroplanner.world.panda.movie import write_panda_gif

                frames = write_panda_gif(
                    recs[0].actions, cfg.seed, cond.failures, gif, make_env(cfg.budget)
                )
                report.written.append(f"wrote {gif} ({frames} frames)")
            elif gif is not None and ci == 0 and pi == 0:
                frames = write_gif(recs[0], cfg.seed, cond.failures, enc, gif)
                report.written.append(f"wrote {gif} ({frames} frames)")
    if plot is not None and cfg.sweep:
        from neuroplanner.plots import success_vs_p

        success_vs_p(report.rows, plot)
        report.written.append(f"wrote {plot}")
    return report


def format_table(rows: list[dict[str, Any]], budgets: tuple[int, ...]) -> str:
    """The markdown table of :class:`ClosedLoopReport` rows."""
    extra = "".join(f" ok@{b} |" for b in budgets)
    head = (
        "| planner | condition | episodes | success % | 95% CI | mean steps | "
        f"steps / expert | shield | inapplicable |{extra}\n"
    )
    head += "|" + "---|" * (9 + len(budgets)) + "\n"
    lines = "".join(
        f"| {r['planner']} | {r['condition']} | {r['episodes']} | {r['success']} | "
        f"{r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['mean_steps']} | {r['steps_over_expert']} | "
        f"{r['shield_interventions']} | {r['inapplicable']} |"
        + "".join(f" {r[f'success_budget_{b}']} |" for b in budgets)
        + "\n"
        for r in rows
    )
    return head + lines


def _clip(text: str, n: int = 40) -> str:
    lines = text.splitlines()
    return "\n".join(lines[:n] + ([f"... {len(lines) - n} more"] if len(lines) > n else []))


def write_gif(
    rec: EpisodeRecord, seed: int, failures: FailureModel, enc: Encoding, path: Path
) -> int:
    """Replay an episode's actions in a fresh env of the same seed and save it as an animated
    GIF: cubes labelled, goals outlined in each cube's colour, the temp cell marked, and a
    caption with the step, the action and whether it failed. Returns the number of frames."""
    from neuroplanner.world import render
    from neuroplanner.world.env import CubeSwap

    env = CubeSwap(enc.domain.grid, enc.domain.continuous)
    env.reset(seed=seed, options={"failures": failures})
    assert env.task is not None
    states, failed = [env.state], []
    for act in rec.actions:
        _, _, _, _, info = env.step(act)
        states.append(env.state)
        failed.append(bool(info.get("failed", False)))
    frames = render.episode_frames(env.domain, env.task, states, rec.actions, failed)
    render.write_gif(frames, path)
    return len(frames)
