"""The swap world's closed loop as one call: every condition x every policy through the harness.

``neuroplanner rollout`` and ``reproduce`` both come here: :func:`closed_loop` builds the
failure conditions of a :class:`RolloutConfig` (one p, a script, a p sweep, stress patterns) as
the harness's :class:`~neuroplanner.world.harness.Condition` (:func:`swap_condition`: the
world's registered id and kwargs, the failure model as every reset's option ``failures``, the
seeds), the policies (the trained planner, and the expert / pyperplan baselines beside it),
runs each pair on the same seeds in the harness's vector loop (:func:`run_episodes`), and
returns a :class:`ClosedLoopReport` that renders the table, the failing traces or JSON;
optionally it writes episode 0 as a GIF and the success-against-p plot.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
from tqdm import tqdm

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.panda_worlds import GRID_ID, swap_env
from neuroplanner.evaluation.rollout import (
    STRESS,
    SWEEP_P,
    EpisodeRecord,
    episode_records,
    summarize_rollouts,
)
from neuroplanner.io import check_out_file
from neuroplanner.world.domain import FailureModel, parse_script
from neuroplanner.world.harness import Condition, EnvRows, make, run_vector
from neuroplanner.world.policy import interventions

if TYPE_CHECKING:
    from neuroplanner.evaluation.policies import SwapPolicy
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
        if self.stress is not None and self.stress not in ("all", "suite", *STRESS):
            raise NeuroplannerError(
                f"unknown stress {self.stress!r}: use all, suite or {list(STRESS)}"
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


def swap_condition(
    failures: FailureModel,
    episodes: int,
    seed: int = 10_000,
    budget: int = 1000,
    *,
    world: str = "grid",
    grid: int = 10,
    continuous: bool = False,
    name: str = "",
) -> Condition:
    """The harness's condition of ``episodes`` swap episodes in ``world`` (``grid``, or a Panda
    swap world of :data:`~neuroplanner.evaluation.panda_worlds.SWAP_ENVS`) under ``failures``:
    its registered id, the env's kwargs (the G x G grid, at most ``budget`` steps), episode
    ``i`` seeded ``seed + i``, and ``failures`` the option of every reset."""
    if episodes < 1 or budget < 1:
        raise NeuroplannerError("episodes and budget must be at least 1")
    if not isinstance(failures, FailureModel):
        raise NeuroplannerError(f"failures must be a FailureModel, got {failures!r}")
    env_id, kwargs = swap_env(world)
    return Condition(
        env_id,
        {"grid": grid, "continuous": continuous, "max_steps": budget, **kwargs},
        tuple(range(seed, seed + episodes)),
        {"failures": failures},
        name,
    )


def conditions(cfg: RolloutConfig, grid: int = 10, continuous: bool = False) -> list[Condition]:
    """The failure conditions ``cfg`` asks for, ``cfg.episodes`` each on the G x G grid (or
    in its Panda world), named as in its table (a Panda world's name added)."""
    cfg.validate()
    if cfg.stress == "suite":
        raise NeuroplannerError("--stress suite is one summary of a run (stress_suite)")
    if cfg.stress is not None:
        named = list(STRESS.items()) if cfg.stress == "all" else [(cfg.stress, STRESS[cfg.stress])]
    elif cfg.sweep:
        named = [(f"p={p}", FailureModel(p)) for p in SWEEP_P]
    else:
        script = parse_script(cfg.script) if cfg.script else None
        name = f"script {cfg.script}, then p={cfg.p}" if script else f"p={cfg.p}"
        named = [(name, FailureModel(cfg.p, script=script))]
    where = "" if cfg.world == "grid" else f" {cfg.world}"
    return [
        swap_condition(
            fm,
            cfg.episodes,
            cfg.seed,
            cfg.budget,
            world=cfg.world,
            grid=grid,
            continuous=continuous,
            name=name + where,
        )
        for name, fm in named
    ]


def run_episodes(
    policy: SwapPolicy,
    cond: Condition,
    *,
    progress: bool = False,
    made: list[gym.Env] | None = None,
) -> list[EpisodeRecord]:
    """``policy`` over the swap condition ``cond`` (:func:`swap_condition`), one row of the
    harness's vector loop (:func:`~neuroplanner.world.harness.run_vector`) per episode; every
    env it built is appended to ``made`` (the Panda tables read their counters)."""
    venv = EnvRows.of(cond)
    bar = tqdm(total=len(cond.seeds), desc=policy.name, disable=not progress, unit="ep")
    runs = run_vector(
        venv,
        policy,
        cond.seeds,
        options=cond.options,
        keep=True,
        on_done=lambda _row: bar.update(1),
    )
    bar.close()
    if made is not None:
        made.extend(venv.envs)
    return episode_records(runs)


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
    cfg.validate()
    for path, flag in ((gif, "--gif"), (plot, "--plot")):
        if path is not None:  # before the work, not after it
            check_out_file(path, flag)
    if cfg.stress == "suite":
        if run == "expert":
            raise NeuroplannerError("--stress suite scores a trained planner, not the expert")
        return ClosedLoopReport(suite=stress_suite(run, episodes=cfg.episodes))
    swap_env(cfg.world)  # an unknown world, or the Panda without pybullet, before the planner
    pols, enc = policies(run, cfg)
    grid, continuous = enc.domain.grid, enc.domain.continuous
    report = ClosedLoopReport(budgets=cfg.budgets)
    for ci, cond in enumerate(conditions(cfg, grid, continuous)):
        failures: FailureModel = cond.options["failures"]
        p = 0.0 if cfg.stress is not None else failures.p  # a stress pattern's row: p 0
        for pi, (pol, n) in enumerate(pols):
            seeds = tuple(range(cfg.seed, cfg.seed + n))  # pyperplan: --baseline-episodes
            recs = run_episodes(pol, replace(cond, seeds=seeds), progress=progress)
            s = summarize_rollouts(recs, interventions(pol), report.budgets, cfg.traces)
            report.rows.append({"planner": pol.name, "condition": cond.name, "p": p, **s})
            if gif is not None and ci == 0 and pi == 0:
                frames = write_gif(recs[0], cond, enc, gif)
                report.written.append(f"wrote {gif} ({frames} frames)")
    if plot is not None and cfg.sweep:
        from neuroplanner.plots import success_vs_p

        success_vs_p(report.rows, plot)
        report.written.append(f"wrote {plot}")
    return report


def stress_suite(run: Path | str, episodes: int = 100, seed: int = 50_000) -> dict:
    """Every named stress pattern, plus the first pick failing k times for every k in 1..200;
    shield off. Returns the overall success and each condition's."""
    from neuroplanner.evaluation.policies import NetworkPolicy
    from neuroplanner.online.planner import load_planner

    conds = {
        **STRESS,
        **{f"first-pick-k{k}": FailureModel(rule="first-pick", k=k) for k in range(1, 201)},
    }
    per: dict[str, float] = {}
    ok = total = 0
    for name, fm in conds.items():
        n = episodes if name in STRESS else 5
        planner = load_planner(run, shield=False, batch=n)
        recs = run_episodes(NetworkPolicy(planner), swap_condition(fm, n, seed, budget=1000))
        k = sum(r.success for r in recs)
        per[name] = round(100 * k / n, 3)
        ok, total = ok + k, total + n
    worst = min(per, key=lambda k: per[k])
    return {
        "success": round(100 * ok / total, 3),
        "episodes": total,
        "worst": worst,
        "worst_success": per[worst],
        "conditions": per,
    }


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


def write_gif(rec: EpisodeRecord, cond: Condition, enc: Encoding, path: Path) -> int:
    """Replay an episode's actions in a fresh env of ``cond``'s world, seeded as its first
    episode, and save it as an animated GIF. The grid: cubes labelled, goals outlined in each
    cube's colour, the temp cell marked, a caption with the step, the action and whether it
    failed; a Panda world: the simulator's camera (``world/panda/movie.py``). Returns the
    number of frames."""
    env = make(cond.world, **cond.kwargs)
    env.reset(seed=cond.seeds[0], options=dict(cond.options))
    if cond.world != GRID_ID:
        from neuroplanner.world.panda.movie import write_panda_gif

        return write_panda_gif(rec.actions, path, env)
    from neuroplanner.world import render

    base: Any = env.unwrapped
    states, failed = [base.state], []
    for act in rec.actions:
        _, _, _, _, info = env.step(act)
        states.append(base.state)
        failed.append(bool(info.get("failed", False)))
    frames = render.episode_frames(base.domain, base.task, states, rec.actions, failed)
    render.write_gif(frames, path)
    return len(frames)
