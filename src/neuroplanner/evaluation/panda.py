"""Planners on the simulated Panda: the world registry for the rollout harness, the success
table (network, expert, replanner on the same seeds), and the physics failure statistics.

The Panda world lives in ``world/panda`` (no torch); this module runs planners in it, so it
sits in ``evaluation`` beside the harness it feeds (``rollout.run_episodes`` with
``make_env``).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.evaluation.panda_worlds import world_factory
from neuroplanner.online.policy import interventions
from neuroplanner.world.domain import Domain, FailureModel, State

if TYPE_CHECKING:
    from neuroplanner.evaluation.rollout_configs import PandaRearrangeRollout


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
    from neuroplanner.evaluation.closed_loop import RolloutConfig, policies
    from neuroplanner.evaluation.rollout import run_episodes, summarize_rollouts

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
                recs = run_episodes(
                    pol,
                    n,
                    FailureModel(p),
                    cfg.budget,
                    cfg.seed,
                    enc.domain.grid,
                    progress=progress,
                    make_env=world_factory(world, made),
                )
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
                    }
                )
                for e in made:
                    e.close()
    return {"rows": rows, "markdown": table_markdown(rows)}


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


# --- the rearrangement task on the Panda ----------------------------------------------------
REARRANGE_WORLDS: dict[str, dict[str, Any]] = {
    "panda": {},
    "panda-notidy": {"tidy": False},
    "panda-notidy-between": {"tidy": False, "between_is_off_cell": True},
    "panda-obstacles": {"obstacles": 2, "obstacle_on_buffer": True},
    "panda-obstacles-cycle": {"obstacles": 2, "obstacle_on_buffer": True, "cycle": True},
    "panda-unspaced": {"spaced": False},  # tasks as random_task draws them, neighbours too
    "panda-camera": {"perception": "camera"},  # cells from rendered depth + segmentation
    "panda-pushed": {"q": 0.05},  # a cube shoved through the simulator with q 0.05 per step
    "panda-random": {"randomize": True},  # friction, mass, cube size, camera drawn per episode
    "panda-camera-random": {"perception": "camera", "randomize": True},
}
"""World name -> :class:`~neuroplanner.world.panda.rearrange_env.PandaRearrange` keywords."""
REARRANGE_PLANNERS = ("model", "model+feedback", "expert", "pyperplan")


@dataclass(frozen=True)
class PandaRearrangeConfig:
    """The rearrangement table on the Panda: planners x worlds x N x p, the same seeds."""

    run: str = "models/rearrange"
    """the rearrangement model"""
    cubes: tuple[int, ...] = (4, 8)
    """comma list of N"""
    ps: tuple[float, ...] = (0.2, 0.45)
    """comma list of failure probabilities"""
    episodes: int = 50
    """episodes per planner and condition"""
    worlds: tuple[str, ...] = ("panda",)
    """comma list of Panda rearrangement worlds (panda, panda-notidy, panda-obstacles, ...)"""
    planners: tuple[str, ...] = REARRANGE_PLANNERS
    """comma list of planners"""
    baseline_episodes: int = 50
    """pyperplan's episodes (it plans afresh at every decision)"""
    seed: int = 30_000
    """seed of episode 0"""
    budget: int | None = None
    """step budget per episode (none: 20 N + 100, as for the abstract world)"""
    q: float | None = None
    """disturbances per step (none: the world's own, 0 but for panda-pushed)"""


def _rearrange_policy(name: str, run: str, domain: Domain) -> Any:
    if name in ("model", "model+feedback"):
        from neuroplanner.online.rearrange import load_rearrange_planner

        return load_rearrange_planner(run, grid=domain.grid)
    if name == "expert":
        from neuroplanner.world.rearrange_env import ExpertPolicy

        return ExpertPolicy(domain)
    if name in ("pyperplan", "fd"):
        from neuroplanner.baselines.rearrange_replan import RearrangeReplanner

        return RearrangeReplanner(name, domain)
    raise NeuroplannerError(f"unknown planner {name!r}: use {', '.join(REARRANGE_PLANNERS)} or fd")


def rearrange_table(
    cfg: PandaRearrangeConfig = PandaRearrangeConfig(), progress: bool = False
) -> dict:
    """Every planner x world x N x p on the Panda, episode ``k`` seeded ``seed + k`` for every
    planner (so they face the same tasks and, while they act alike, the same perturbations);
    shield off, every episode counted. Returns ``rows`` and ``markdown``; with ``progress``
    each row is also printed to stderr as JSON when done."""
    import json
    import sys

    from neuroplanner.world.panda import require_pybullet

    require_pybullet()
    from neuroplanner.world.panda.rearrange_env import PandaRearrange, run_panda_episode

    for w in cfg.worlds:
        if w not in REARRANGE_WORLDS:
            raise NeuroplannerError(
                f"unknown world {w!r}: use one of {', '.join(REARRANGE_WORLDS)}"
            )
    rows = []
    for world in cfg.worlds:
        for n in cfg.cubes:
            for p in cfg.ps:
                kw = dict(REARRANGE_WORLDS[world])
                if cfg.q is not None:
                    kw["q"] = cfg.q
                env = PandaRearrange(cubes=n, p=p, max_steps=cfg.budget, **kw)
                for name in cfg.planners:
                    pol = _rearrange_policy(name, cfg.run, env.domain)
                    fb = name.endswith("+feedback")
                    env.with_feedback = fb
                    k = cfg.baseline_episodes if name in ("pyperplan", "fd") else cfg.episodes
                    recs = [run_panda_episode(pol, env, cfg.seed + e, fb) for e in range(k)]
                    rows.append(rearrange_row(name, world, n, p, recs))
                    if progress:  # a row as soon as it is done: long runs keep what they did
                        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return {"rows": rows, "markdown": rearrange_markdown(rows)}


def panda_rearrange_rollout(run: str, cfg: PandaRearrangeRollout) -> dict:
    """``neuroplanner rollout models/rearrange --world panda[-notidy|-obstacles] --cubes N
    --p P --episodes E [--baseline expert,pyperplan]``: the rearrangement planner on the
    Panda with the motion planner's feedback as its input (``model+feedback``; ``expert``
    alone for ``run == "expert"``), and the baselines on the same seeds. Returns the record
    (``rows`` as :func:`rearrange_table`'s, with the rollout report's keys)."""
    from neuroplanner.evaluation.rearrange_run import model_dir

    if cfg.world not in REARRANGE_WORLDS:
        raise NeuroplannerError(
            f"--world {cfg.world} is a swap world; a rearrangement runs on "
            f"{', '.join(REARRANGE_WORLDS)}"
        )
    path = "models/rearrange" if run == "expert" else run
    if run != "expert":
        found = model_dir(run)
        if found is None:
            raise NeuroplannerError(f"{run} is not a rearrangement model")
        path = str(found)
    planners = ("expert",) if run == "expert" else ("model+feedback", *cfg.baseline)
    rc = PandaRearrangeConfig(
        run=path,
        cubes=(cfg.cubes,),
        ps=(cfg.p,),
        episodes=cfg.episodes,
        worlds=(cfg.world,),
        planners=tuple(dict.fromkeys(planners)),
        baseline_episodes=cfg.baseline_episodes,
        seed=cfg.seed,
        q=cfg.disturb or None,
    )
    rows = rearrange_table(rc)["rows"]
    for r in rows:
        r["condition"] = f"N={r['cubes']} G=10 p={r['p']} {r['world']}"
        r["steps_over_expert"] = None
        r["failures_total"] = round(r["failed_primitives_per_episode"] * r["episodes"])
        r["failing_traces"] = []
    return {"rows": rows}


def rearrange_row(planner: str, world: str, n: int, p: float, recs: list[dict]) -> dict:
    """One line of the table from the episode records of :func:`run_panda_episode`."""
    from neuroplanner.evaluation.rollout import wilson

    k = len(recs)
    ok = sum(r["success"] for r in recs)
    lo, hi = wilson(ok, k)
    wall = [r["wall_s"] for r in recs]
    cpu = [r["cpu_s"] for r in recs]
    return {
        "planner": planner,
        "world": world,
        "cubes": n,
        "p": p,
        "episodes": k,
        "success": round(100 * ok / k, 1),
        "ci_low": round(lo, 2),
        "ci_high": round(hi, 2),
        "mean_steps": round(float(np.mean([r["steps"] for r in recs])), 2),
        "failed_primitives_per_episode": round(float(np.mean([r["failures"] for r in recs])), 2),
        "infeasible_commands": int(sum(r["infeasible"] for r in recs)),
        "episodes_with_infeasible": int(sum(r["infeasible"] > 0 for r in recs)),
        "inapplicable": int(sum(r["inapplicable"] for r in recs)),
        "lost": int(sum(r["lost"] for r in recs)),
        "tidied": int(sum(r["tidied"] for r in recs)),
        "off_cell_decisions": int(sum(r["off_cell"] for r in recs)),
        "wall_s_per_episode": round(float(np.mean(wall)), 3),
        "wall_s_median": round(float(np.median(wall)), 3),
        "cpu_s_per_episode": round(float(np.mean(cpu)), 3),
        "sim_steps_per_episode": round(float(np.mean([r["sim_steps"] for r in recs]))),
        "livelocks": int(sum(bool(r.get("livelock")) for r in recs)),
        "disturbances": int(sum(r.get("disturbed", 0) for r in recs)),
        "percepts": int(sum(r.get("percepts", 0) for r in recs)),
        "percept_wrong": int(sum(r.get("percept_wrong", 0) for r in recs)),
        "failed_seeds": [r["seed"] for r in recs if not r["success"]][:10],
    }


def rearrange_markdown(rows: Sequence[dict]) -> str:
    cols = (
        "| planner | world | N | p | episodes | success % | 95% CI | mean steps | failed prim. "
        "/ ep | infeasible commands (episodes) | inapplicable | cube lost | tidied | off-cell "
        "decisions | livelocks | pushes | perception wrong | wall s / ep (median) | CPU s / ep "
        "|\n" + "|---" * 19 + "|\n"
    )
    return cols + "".join(
        f"| {r['planner']} | {r['world']} | {r['cubes']} | {r['p']} | {r['episodes']} | "
        f"{r['success']} | {r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['mean_steps']} | "
        f"{r['failed_primitives_per_episode']} | {r['infeasible_commands']} "
        f"({r['episodes_with_infeasible']}) | {r['inapplicable']} | {r['lost']} | "
        f"{r['tidied']} | {r['off_cell_decisions']} | {r['livelocks']} | {r['disturbances']} | "
        f"{_wrong(r)} | {r['wall_s_per_episode']} "
        f"({r['wall_s_median']}) | {r['cpu_s_per_episode']} |\n"
        for r in rows
    )


def _wrong(r: dict) -> str:
    """Cube reports the camera got wrong, of all it made ('-' with the true poses)."""
    if not r["percept_wrong"] and r["world"].find("camera") < 0:
        return "-"
    return (
        f"{r['percept_wrong']} / {r['percepts']} ({100 * r['percept_wrong'] / r['percepts']:.2f} %)"
    )


def off_cell_check(
    run: str = "models/rearrange",
    cubes: Sequence[int] = (2, 4, 8),
    states: int = 2000,
    seed: int = 0,
) -> list[dict]:
    """What the rearrangement planner does with a cube perception finds on no cell (no physics).

    Random tasks and legal states on the 10 x 10 grid; one table cube ``c`` (not the held one)
    is made off-cell: the observation shows it at its cell ``x`` (the nearest cell), and the
    truth is a cube between cells there. The reference is the expert on the *same state with
    ``c`` on a neutral free cell* (no start, goal, buffer or cube there), the cell ``x``
    infeasible: its optimal actions minus a place on ``x``. ``c`` lies anywhere, or over its own
    goal cell (the case that looks placed when projected), or over its own goal with every other
    cube on its goal and the hand empty (the table looks solved). Counted per N, for the planner
    without feedback (the projection: ``c`` seen on ``x``) and with ``Feedback(off_cell={c},
    cells={x})``: decisions among those optimal actions, and ``Done`` on an unsolved table.
    States where no optimal action is left feasible are skipped (counted in ``skipped``)."""
    from neuroplanner.online.rearrange import load_rearrange_planner
    from neuroplanner.world.domain import Primitive, Task
    from neuroplanner.world.feedback import Feedback
    from neuroplanner.world.rearrange import optimal_actions, random_state, random_task

    dom = Domain(10)
    planner = load_rearrange_planner(run, grid=10)
    rng = np.random.default_rng(seed)
    out = []
    modes = ("anywhere", "over its own goal", "over its own goal, the rest solved")
    for n, mode in ((n, m) for n in cubes for m in modes):
        own_goal = mode != "anywhere"
        counts = Counter[str]()
        while counts["states"] < states:
            task = random_task(dom, n, rng)
            st = random_state(dom, n, rng)
            if mode.endswith("solved"):
                st = State(task.goal, None)
            table = [i for i, q in enumerate(st.positions) if q is not None]
            c = int(rng.choice(table))
            if own_goal:  # c lies (off-cell) over its own goal: it looks placed when projected
                pos = list(st.positions)
                j = next((k for k, q in enumerate(pos) if q == task.goal[c]), None)
                if j is not None:
                    pos[j] = pos[c]
                pos[c] = task.goal[c]
                st = State(tuple(pos), st.held)
            x = st.positions[c]
            assert x is not None
            taken = {(q[0], q[1]) for q in (*st.positions, *task.goal, task.temp) if q is not None}
            taken |= {(q[0], q[1]) for q in task.start}
            free = [(float(i), float(j)) for i in range(10) for j in range(10)]
            free = [f for f in free if f not in taken]
            if not free:
                counts["skipped"] += 1
                continue
            neutral = free[int(rng.integers(len(free)))]
            ref_state = State(
                tuple(neutral if i == c else q for i, q in enumerate(st.positions)), st.held
            )
            best = [
                a
                for a in optimal_actions(dom, task, ref_state)
                if a.target is None or (a.target[0], a.target[1]) != (x[0], x[1])
            ]
            if not best:
                counts["skipped"] += 1
                continue
            counts["states"] += 1
            planner.reset(Task(task.start, task.goal, task.temp))
            for key, fb in (
                ("no_feedback", None),
                ("feedback", Feedback.of(cells=[x], off_cell=[c])),
            ):
                a = planner.act(st, feedback=fb)
                counts[f"{key}_optimal"] += a in best
                counts[f"{key}_done_unsolved"] += a.kind is Primitive.DONE
        k = counts["states"]
        out.append(
            {
                "cubes": n,
                "off_cell_cube": mode,
                "states": k,
                "skipped": counts["skipped"],
                "no_feedback_optimal_pct": round(100 * counts["no_feedback_optimal"] / k, 2),
                "no_feedback_done_unsolved": counts["no_feedback_done_unsolved"],
                "feedback_optimal_pct": round(100 * counts["feedback_optimal"] / k, 2),
                "feedback_done_unsolved": counts["feedback_done_unsolved"],
            }
        )
    return out


# --- failures from physics -------------------------------------------------------------------
def outcome_stats(
    p: float = 0.45, episodes: int = 200, seed: int = 20_000, world: str = "panda"
) -> dict:
    """The expert drives ``episodes`` Panda episodes at ``p``; per primitive and perturbation
    kind, the rate of each outcome perception saw; and where dropped cubes landed, against
    the abstract failure model's uniformly random free cell."""
    from neuroplanner.evaluation.policies import expert_policy
    from neuroplanner.evaluation.rollout import run_episodes
    from neuroplanner.world.encoding import Encoding

    made: list[gym.Env] = []
    enc = Encoding(Domain())
    run_episodes(
        expert_policy(enc),
        episodes,
        FailureModel(p),
        1000,
        seed,
        make_env=world_factory(world, made),
    )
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
    from neuroplanner.evaluation.closed_loop import RolloutConfig, policies
    from neuroplanner.evaluation.rollout import run_episodes
    from neuroplanner.world.panda.movie import write_panda_gif

    pol, enc = policies(run, RolloutConfig(episodes=1, shield=False))
    make = world_factory(world)
    assert make is not None
    rec = run_episodes(pol[0][0], 1, FailureModel(p), 200, seed, enc.domain.grid, make_env=make)[0]
    frames = write_panda_gif(rec.actions, seed, FailureModel(p), path, make(200))
    return (
        f"wrote {path} ({frames} frames): {pol[0][0].name} on the Panda, {rec.steps} steps, "
        f"{rec.failures} failed primitives, {'solved' if rec.success else 'NOT solved'}"
    )
