"""Simulation speed of the rearrangement task on the Panda: whole episodes, headless, one core.

The same episodes (seeds 0..E-1, p 0.2) for N = 4 and 8 cubes, driven by the optimal expert,
the shipped rearrangement model, and the model with the motion planner's feedback (which
costs a feasibility check of every cube before a pick and of the cells near every body before
a place), each ``--repeats`` times in the same run. Reported: wall and CPU seconds per episode
(median, min-max over the repeats), primitives and simulator steps per episode, the real-time
factor (simulated / CPU seconds). CPU seconds are what one free core takes; on a shared,
loaded machine the wall clock also counts waiting for a core.
Run: ``python bench/bench_panda_rearrange.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics

os.environ.setdefault("OMP_NUM_THREADS", "1")

from neuroplanner.evaluation.panda_rearrange import run_panda_episode
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.world.panda.rearrange_env import PandaRearrange
from neuroplanner.world.rearrange_env import ExpertPolicy


def run(n: int, planner: str, episodes: int, p: float, model: str) -> dict:
    env = PandaRearrange(cubes=n, p=p)
    pol = ExpertPolicy(env.domain) if planner == "expert" else load_rearrange_planner(model)
    fb = planner.endswith("+feedback")
    env.with_feedback = fb
    recs = [run_panda_episode(pol, env, ep, fb) for ep in range(episodes)]
    k = len(recs)
    return {
        "wall": sum(r["wall_s"] for r in recs) / k,
        "cpu": sum(r["cpu_s"] for r in recs) / k,
        "steps": sum(r["steps"] for r in recs) / k,
        "sim_steps": sum(r["sim_steps"] for r in recs) / k,
        "sim_s": sum(r["sim_steps"] for r in recs) * env.cfg.timestep / k,
        "ok": sum(r["success"] for r in recs),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--p", type=float, default=0.2)
    ap.add_argument("--cubes", default="4,8")
    ap.add_argument("--planners", default="expert,model,model+feedback")
    ap.add_argument("--model", default="models/rearrange")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for n in (int(x) for x in a.cubes.split(",")):
        for planner in a.planners.split(","):
            runs = [run(n, planner, a.episodes, a.p, a.model) for _ in range(a.repeats)]
            walls, cpus = [r["wall"] for r in runs], [r["cpu"] for r in runs]
            cpu = statistics.median(cpus)
            rows.append(
                {
                    "cubes": n,
                    "planner": planner,
                    "episodes": a.episodes,
                    "p": a.p,
                    "wall_s_per_episode_median": round(statistics.median(walls), 3),
                    "wall_min": round(min(walls), 3),
                    "wall_max": round(max(walls), 3),
                    "cpu_s_per_episode_median": round(cpu, 3),
                    "cpu_min": round(min(cpus), 3),
                    "cpu_max": round(max(cpus), 3),
                    "primitives_per_episode": round(runs[0]["steps"], 1),
                    "sim_steps_per_episode": round(runs[0]["sim_steps"]),
                    "real_time_factor_cpu": round(runs[0]["sim_s"] / cpu, 1),
                    "solved": f"{runs[0]['ok']}/{a.episodes}",
                }
            )
    if a.json:
        print(json.dumps(rows, indent=2))
        return
    print(
        "| N | planner | wall s / episode (median, min-max) | CPU s / episode (median, min-max)"
        " | primitives / episode | sim steps / episode | real-time factor (CPU) | solved |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['cubes']} | {r['planner']} | {r['wall_s_per_episode_median']} "
            f"({r['wall_min']}-{r['wall_max']}) | {r['cpu_s_per_episode_median']} "
            f"({r['cpu_min']}-{r['cpu_max']}) | {r['primitives_per_episode']} | "
            f"{r['sim_steps_per_episode']} | {r['real_time_factor_cpu']} | {r['solved']} |"
        )
    print(f"\nload: {os.getloadavg()[0]:.2f} (1 min average), {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
