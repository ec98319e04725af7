"""Simulation speed of the Panda world: whole swap episodes, headless, one core.

Each configuration runs the same episodes (the expert at p 0.2, seeds 0..E-1) ``--repeats``
times; reported per configuration: wall seconds per episode (median and min-max over the
repeats), simulator steps per second and the real-time factor (simulated / wall seconds).
CPU seconds (``time.process_time``) are what one free core would take: on a shared,
loaded machine the wall clock also counts time spent waiting for a core. The first row is
the default configuration; the others are the knobs tuned for speed, timed
in the same run so that they compare as ratios. Run: ``python bench/bench_panda.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

from neuroplanner.world.domain import FailureModel
from neuroplanner.world.expert import Expert
from neuroplanner.world.panda.env import PandaSwap
from neuroplanner.world.panda.primitives import MotionConfig
from neuroplanner.world.panda.scene import SceneConfig

VARIANTS = {
    "default": (SceneConfig(), MotionConfig()),
    "arm links out of contact": (SceneConfig(arm_collisions=False), MotionConfig()),
    "solver 50 iterations": (SceneConfig(solver_iterations=50), MotionConfig()),
    "control every step": (SceneConfig(), MotionConfig(control_every=1)),
    "slower motions x1.5": (
        SceneConfig(),
        replace(MotionConfig(), move_s=0.9, descend_s=0.45, lift_s=0.45, grip_s=0.225),
    ),
}


def run(scene: SceneConfig, motion: MotionConfig, episodes: int, p: float) -> dict:
    env = PandaSwap(p=p, scene=scene, motion=motion)
    steps0 = env.scene.steps
    ok = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for ep in range(episodes):
        env.reset(seed=ep, options={"failures": FailureModel(p)})
        ex = Expert(env.domain)
        ex.reset(env.task)
        for _ in range(200):
            _, r, term, trunc, _ = env.step(ex.act(env.state))
            if term or trunc:
                break
        ok += int(r)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = env.scene.steps - steps0
    return {
        "wall": wall / episodes,
        "cpu": cpu / episodes,
        "steps": steps / episodes,
        "ok": ok,
        "sim_s": steps * scene.timestep / episodes,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--p", type=float, default=0.2)
    ap.add_argument("--only", default=None, help="run just this variant")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for name, (scene, motion) in VARIANTS.items():
        if a.only and name != a.only:
            continue
        runs = [run(scene, motion, a.episodes, a.p) for _ in range(a.repeats)]
        walls = [r["wall"] for r in runs]
        cpus = [r["cpu"] for r in runs]
        med = statistics.median(walls)
        rows.append(
            {
                "variant": name,
                "episodes": a.episodes,
                "p": a.p,
                "wall_s_per_episode_median": round(med, 3),
                "wall_min": round(min(walls), 3),
                "wall_max": round(max(walls), 3),
                "cpu_s_per_episode_median": round(statistics.median(cpus), 3),
                "steps_per_episode": round(runs[0]["steps"]),
                "steps_per_s": round(runs[0]["steps"] / med),
                "real_time_factor": round(runs[0]["sim_s"] / med, 1),
                "steps_per_cpu_s": round(runs[0]["steps"] / statistics.median(cpus)),
                "real_time_factor_cpu": round(runs[0]["sim_s"] / statistics.median(cpus), 1),
                "solved": f"{runs[0]['ok']}/{a.episodes}",
            }
        )
    if a.json:
        print(json.dumps(rows, indent=2))
        return
    print(
        "| variant | wall s / episode (median, min-max) | CPU s / episode | sim steps / "
        "episode | steps / s (wall, CPU) | real-time factor (wall, CPU) | solved |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['variant']} | {r['wall_s_per_episode_median']} ({r['wall_min']}-"
            f"{r['wall_max']}) | {r['cpu_s_per_episode_median']} | {r['steps_per_episode']} | "
            f"{r['steps_per_s']}, {r['steps_per_cpu_s']} | "
            f"{r['real_time_factor']}, {r['real_time_factor_cpu']} | {r['solved']} |"
        )
    print(f"\nload: {os.getloadavg()[0]:.2f} (1 min average), {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
