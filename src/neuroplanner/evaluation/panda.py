"""Planners on the simulated Panda: the swap's success table (network, expert, replanner on
the same seeds), the physics failure statistics and the demo GIF (the rearrangement task on the
Panda: :mod:`neuroplanner.evaluation.panda_rearrange`).

The Panda world lives in ``world/panda`` (no torch); this module runs planners in it, so it
sits in ``evaluation`` beside the swap's closed loop it calls (``closed_loop.run_episodes`` on
a ``swap_condition`` of a Panda world).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Domain, FailureModel, State
from neuroplanner.world.policy import interventions


@dataclass(frozen=True)
class PandaTableConfig:
    """The Panda success table: which planners, worlds, failure probabilities, episodes."""

    run: str = "models/swap-memory"
    """the swap model (or 'expert')"""
    ps: tuple[float, ...] = (0.2, 0.45)
    """comma list of failure probabilities"""
    episodes: int = 200
    """episodes per planner and condition"""
    worlds: tuple[str, ...] = ("panda",)
    """comma list of Panda swap worlds (panda, panda-notidy, panda-obstacles, ...)"""
    baselines: tuple[str, ...] = ("expert", "pyperplan")
    """comma list of baselines beside the model"""
    baseline_episodes: int = 200
    """pyperplan's episodes (the expert always runs --episodes)"""
    budget: int = 1000
    """step budget per episode"""
    seed: int = 10_000
    """seed of episode 0"""
    shield: bool = False
    """the model's safety shield"""
    rearrange: str | None = "models/rearrange"
    """the rearrangement planner on the same swap episodes (its N = 2 case); '' leaves it out"""


def rearrange_swap_policy(run: str, domain: Domain) -> Any:
    """The rearrangement planner (``models/rearrange``) behind the swap harness's batched
    policy API: each episode's swap task (start cells, swapped goals, temp cell = buffer) is
    read off its first observation, as the expert's is, and every decision is the planner's
    stateless ``act_batch`` on (task, state)."""
    from neuroplanner.evaluation.policies import PerRow
    from neuroplanner.online.rearrange import load_rearrange_planner
    from neuroplanner.world.domain import swap_task
    from neuroplanner.world.encoding import Encoding

    planner = load_rearrange_planner(run, grid=domain.grid)
    tasks: dict[int, Any] = {}

    def decide(row: int, state: State, temp: Any) -> Any:
        if row not in tasks:
            a0, b0 = state.positions[0], state.positions[1]
            if a0 is None or b0 is None or temp is None:
                raise NeuroplannerError("a swap episode starts with both cubes down")
            tasks[row] = swap_task(a0, b0, temp)
        return planner.act_batch([tasks[row]], [state])[0]

    name = run.rstrip("/").split("/")[-1]
    return PerRow(name, decide, tasks.clear, Encoding(domain))


def panda_table(cfg: PandaTableConfig = PandaTableConfig(), progress: bool = False) -> dict:
    """Every planner x world x p on the same seeds; returns ``rows`` and ``markdown``."""
    from neuroplanner.evaluation.closed_loop import (
        RolloutConfig,
        policies,
        run_episodes,
        swap_condition,
    )
    from neuroplanner.evaluation.rollout import summarize_rollouts

    rc = RolloutConfig(
        episodes=cfg.episodes,
        shield=cfg.shield,
        baseline=cfg.baselines,
        baseline_episodes=cfg.baseline_episodes,
        budget=cfg.budget,
        seed=cfg.seed,
    )
    rows = []
    for world in cfg.worlds:
        for p in cfg.ps:
            pols, enc = policies(cfg.run, rc)
            if cfg.rearrange:
                pols.insert(1, (rearrange_swap_policy(cfg.rearrange, enc.domain), cfg.episodes))
            for pol, n in pols:
                made: list[gym.Env] = []
                t0 = time.perf_counter()
                cond = swap_condition(
                    FailureModel(p), n, cfg.seed, cfg.budget, world=world, grid=enc.domain.grid
                )
                recs = run_episodes(pol, cond, progress=progress, made=made)
                wall = time.perf_counter() - t0
                s = summarize_rollouts(recs, interventions(pol), (), 1)
                envs = [e.unwrapped for e in made]
                rows.append(
                    {
                        "planner": pol.name,
                        "world": world,
                        "p": p,
                        **s,
                        "infeasible_commands": int(
                            sum(getattr(e, "infeasible_commands", 0) for e in envs)
                        ),
                        "lost": int(sum(getattr(e, "lost", False) for e in envs)),
                        "wall_s_per_episode": round(wall / n, 3),
                        "failing_seeds": failing_seeds(cond.seeds, recs),
                        **_sensed(envs),
                    }
                )
                for e in made:
                    e.close()
    return {"rows": rows, "markdown": table_markdown(rows)}


def failing_seeds(seeds: Sequence[int], recs: Sequence[Any]) -> list[int]:
    """The seeds of the episodes that were not solved (the rows of one condition)."""
    return [int(s) for s, r in zip(seeds, recs, strict=True) if not r.success]


def _sensed(envs: Sequence[Any]) -> dict[str, Any]:
    """Livelocks, pushes (``q``) and the camera's wrong cube reports over ``envs``' episodes
    (each env of the swap harness runs one), for the JSON rows of the worlds that have them."""
    out: dict[str, Any] = {}
    if any(hasattr(e, "livelocked") for e in envs):
        out["livelocks"] = int(sum(bool(getattr(e, "livelocked", None)) for e in envs))
    if any(getattr(e, "disturbance", None) and e.disturbance.q > 0 for e in envs):
        out["pushes"] = int(sum(getattr(e, "pushes", 0) for e in envs))
    if any(getattr(e, "camera", None) is not None for e in envs):
        seen = sum(e.percepts for e in envs)
        out["percept_wrong_pct"] = round(100 * sum(e.percept_wrong for e in envs) / max(1, seen), 3)
    return out


def table_markdown(rows: Sequence[dict]) -> str:
    head = (
        "| planner | world | p | episodes | success % | 95% CI | mean steps | infeasible "
        "commands | cube lost | inapplicable | wall s / episode |\n" + "|---" * 11 + "|\n"
    )
    return head + "".join(
        f"| {r['planner']} | {r['world']} | {r['p']} | {r['episodes']} | {r['success']} | "
        f"{r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['mean_steps']} | "
        f"{r['infeasible_commands']} | {r['lost']} | {r['inapplicable']} | "
        f"{r['wall_s_per_episode']} |\n"
        for r in rows
    )


# --- failures from physics -------------------------------------------------------------------
def outcome_stats(
    p: float = 0.45, episodes: int = 200, seed: int = 20_000, world: str = "panda"
) -> dict:
    """The expert drives ``episodes`` Panda episodes at ``p``; per primitive and perturbation
    kind, the rate of each outcome perception saw; and where dropped cubes landed, against
    the abstract failure model's uniformly random free cell."""
    from neuroplanner.evaluation.closed_loop import run_episodes, swap_condition
    from neuroplanner.evaluation.policies import expert_policy
    from neuroplanner.world.encoding import Encoding

    made: list[gym.Env] = []
    enc = Encoding(Domain())
    cond = swap_condition(FailureModel(p), episodes, seed, 1000, world=world)
    run_episodes(expert_policy(enc), cond, made=made)
    counts: Counter[tuple[str, str, str]] = Counter()
    dist: list[float] = []
    off_grid = 0
    for e in made:
        for step in e.unwrapped.log:  # type: ignore[attr-defined]
            pert = step["perturbation"] or "none"
            out = step["outcome"] or f"infeasible: {step['infeasible']}"
            counts[(step["primitive"], pert, out)] += 1
            if step["primitive"] == "PLACE" and step["failed"] and step["landing"] is not None:
                dist.append(step["landing_dist"])
                off_grid += step["landing_off_grid"]
        e.close()
    per: dict[str, dict[str, Any]] = {}
    for (prim, pert, out), k in sorted(counts.items()):
        key = f"{prim} / {pert}"
        per.setdefault(key, {"n": 0, "outcomes": {}})
        per[key]["n"] += k
        per[key]["outcomes"][out] = k
    for v in per.values():
        v["outcomes"] = {o: round(100 * k / v["n"], 2) for o, k in v["outcomes"].items()}
    return {
        "p": p,
        "episodes": episodes,
        "per_primitive": per,
        "failed_place_landing": _landing_summary(dist, off_grid),
        "abstract_failed_place_landing": abstract_landing(),
    }


def _landing_summary(dist: list[float], off_grid: int) -> dict:
    if not dist:
        return {"n": 0}
    d = np.asarray(dist)
    return {
        "n": len(d),
        "mean_cells_from_target": round(float(d.mean()), 2),
        "median_cells_from_target": round(float(np.median(d)), 2),
        "within_1.5_cells_pct": round(100 * float((d <= 1.5).mean()), 1),
        "off_grid_pct": round(100 * off_grid / len(d), 1),
    }


def abstract_landing(n: int = 20_000, seed: int = 0) -> dict:
    """The abstract world's failed place: a uniformly random free cell other than the target
    (``Domain.apply_failed``), distance from the target, from random two-cube states."""
    rng = np.random.default_rng(seed)
    dom = Domain()
    d = []
    for _ in range(n):
        other = dom.random_pos(rng)
        target = dom.random_free(rng, State((other,)), avoid=[])
        st = State((None, other), held=0)
        from neuroplanner.world.domain import place

        got = dom.apply_failed(st, place(*target), rng).positions[0]
        assert got is not None
        d.append(float(np.hypot(got[0] - target[0], got[1] - target[1])))
    return _landing_summary(d, 0)


def panda_demo(
    run: str, path: str, p: float = 0.2, seed: int = 10_000, world: str = "panda"
) -> str:
    """One episode of ``run`` (a model, or ``expert``) on the Panda, written as a captioned
    GIF from the simulator's camera; for ``make demo``. Returns a one-line summary."""
    from neuroplanner.evaluation.closed_loop import (
        RolloutConfig,
        policies,
        run_episodes,
        swap_condition,
        write_gif,
    )

    pol, enc = policies(run, RolloutConfig(episodes=1, shield=False))
    if world == "grid":
        raise NeuroplannerError("the Panda demo runs in a Panda world, not the grid")
    cond = swap_condition(FailureModel(p), 1, seed, 200, world=world, grid=enc.domain.grid)
    rec = run_episodes(pol[0][0], cond)[0]
    frames = write_gif(rec, cond, enc, Path(path))
    return (
        f"wrote {path} ({frames} frames): {pol[0][0].name} on the Panda, {rec.steps} steps, "
        f"{rec.failures} failed primitives, {'solved' if rec.success else 'NOT solved'}"
    )
