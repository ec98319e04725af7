"""The rearrangement task on the simulated Panda: its worlds, the table (the learned planner,
with and without motion-planner feedback, the expert and pyperplan on the same seeds), the
rollout of one model, and the off-cell check of the planner's recovery.

The swap's Panda table and the physics failure statistics: :mod:`neuroplanner.evaluation.panda`.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from neuroplanner.errors import NeuroplannerError
from neuroplanner.world.domain import Domain, State
from neuroplanner.world.harness import run_episode

if TYPE_CHECKING:
    from neuroplanner.evaluation.rollout_configs import PandaRearrangeRollout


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
    probe: bool = False
    """measure the deepest interpenetration of any cube at every simulator step"""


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
    from neuroplanner.world.panda.rearrange_env import PandaRearrange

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
                env.scene.probe = cfg.probe
                for name in cfg.planners:
                    pol = _rearrange_policy(name, cfg.run, env.domain)
                    fb = name.endswith("+feedback")
                    env.with_feedback = fb
                    k = cfg.baseline_episodes if name in ("pyperplan", "fd") else cfg.episodes
                    recs = []
                    for e in range(k):
                        recs.append(run_panda_episode(pol, env, cfg.seed + e, fb))
                        if progress:  # each episode's line: a long run shows what it did
                            line = {x: v for x, v in recs[-1].items() if x != "actions"}
                            print(
                                json.dumps({"planner": name, **line}), file=sys.stderr, flush=True
                            )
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
    from neuroplanner.evaluation.rearrange.entry import model_dir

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
        "recovery_pushes": int(sum(r.get("recoveries", 0) for r in recs)),
        "pushes_touching_another_cube": int(sum(r.get("push_touched", 0) for r in recs)),
        "max_penetration_mm": max(
            (r["deepest_mm"] for r in recs if r.get("deepest_mm") is not None), default=None
        ),
        "max_penetration_where": max(
            (
                (r["deepest_mm"], f"seed {r['seed']}: {r['deepest_where']}")
                for r in recs
                if r.get("deepest_mm") is not None
            ),
            default=(None, None),
        )[1],
    }


def rearrange_markdown(rows: Sequence[dict]) -> str:
    cols = (
        "| planner | world | N | p | episodes | success % | 95% CI | mean steps | failed prim. "
        "/ ep | infeasible commands (episodes) | inapplicable | cube lost | tidied | off-cell "
        "decisions | livelocks | pushes | perception wrong | wall s / ep (median) | CPU s / ep "
        "| recovery pushes | max interpenetration mm |\n" + "|---" * 21 + "|\n"
    )
    return cols + "".join(
        f"| {r['planner']} | {r['world']} | {r['cubes']} | {r['p']} | {r['episodes']} | "
        f"{r['success']} | {r['ci_low']:.2f}-{r['ci_high']:.2f} | {r['mean_steps']} | "
        f"{r['failed_primitives_per_episode']} | {r['infeasible_commands']} "
        f"({r['episodes_with_infeasible']}) | {r['inapplicable']} | {r['lost']} | "
        f"{r['tidied']} | {r['off_cell_decisions']} | {r['livelocks']} | {r['disturbances']} | "
        f"{_wrong(r)} | {r['wall_s_per_episode']} "
        f"({r['wall_s_median']}) | {r['cpu_s_per_episode']} | {r.get('recovery_pushes', 0)} | "
        f"{'-' if r.get('max_penetration_mm') is None else r['max_penetration_mm']} |\n"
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


def run_panda_episode(
    policy: Any,
    env: Any,
    seed: int,
    use_feedback: bool = False,
    options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One episode of a rearrangement ``policy`` (``reset(task)``, ``act(state)``, with
    ``use_feedback`` ``act(state, feedback=info["feedback"])``) on the Panda
    (:class:`~neuroplanner.world.panda.rearrange_env.PandaRearrange`), seeded ``seed``, in the
    harness's scalar loop (:func:`neuroplanner.world.harness.run_episode`).

    Returns the record: ``success`` (``Done`` on a solved table, nothing lost, no livelock:
    the env's ``is_success``), ``steps``, ``failures`` (primitives that perception judged
    failed), ``infeasible`` (commands the motion planner refused), ``inapplicable``, ``lost``,
    ``tidied`` (cubes the reflex set back), ``off_cell`` (decisions taken with a cube not flat
    on one cell), ``sim_steps``, ``wall_s``, ``cpu_s`` (the env and the policy together),
    ``livelock`` (the env's report if it ended the episode for want of progress, else
    ``None``), ``disturbed`` (pushes) and the ``actions``.
    """
    from neuroplanner.world.panda.rearrange_env import feedback_of
    from neuroplanner.world.rearrange_env import state_of

    off_cell = 0

    def view(e: Any, obs: Any, info: dict[str, Any]) -> Any:
        nonlocal off_cell
        off_cell += bool(env.off_cell())
        return (state_of(obs), feedback_of(info)) if use_feedback else state_of(obs)

    t0, c0, s0 = time.perf_counter(), time.process_time(), env.scene.steps
    env.scene.deepest = (0.0, "")
    pol = _WithFeedback(policy) if use_feedback else policy
    rec = run_episode(env, pol, seed, options=options, view=view, keep=True)
    infos = rec.infos
    return {
        "seed": seed,
        "actions": [str(a) for a in rec.actions],
        "inapplicable": sum(i["inapplicable"] is not None for i in infos),
        "tidied": sum(len(i.get("tidied") or []) for i in infos),
        "off_cell": off_cell,
        "livelock": infos[-1].get("livelock") if infos else None,
        "disturbed": sum(i.get("disturbed") is not None for i in infos),
        "success": rec.success,
        "steps": rec.steps,
        "failures": env.primitive_failures,
        "infeasible": env.infeasible_commands,
        "lost": env.lost,
        "sim_steps": env.scene.steps - s0,
        "percepts": env.percepts,
        "percept_wrong": env.percept_wrong,
        "recoveries": env.recoveries,
        "push_touched": env.push_touched,
        "deepest_mm": round(1000 * env.scene.deepest[0], 3) if env.scene.probe else None,
        "deepest_where": env.scene.deepest[1] if env.scene.probe else None,
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
    }


@dataclass
class _WithFeedback:
    """A rearrangement policy that takes the motion planner's feedback as a keyword, seen by
    the harness as one of the contract: ``act((state, feedback))``."""

    policy: Any

    @property
    def name(self) -> str:
        return str(self.policy.name)

    def reset(self, task: Any) -> None:
        self.policy.reset(task)

    def act(self, obs: tuple[Any, Any]) -> Any:
        state, feedback = obs
        return self.policy.act(state, feedback=feedback)
