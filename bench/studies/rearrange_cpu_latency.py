"""Batch-1 decision time of the learned planner in wall and in CPU (process) seconds.

    PYTHONPATH=src OMP_NUM_THREADS=1 python bench/studies/rearrange_cpu_latency.py

On a shared machine the wall time of one decision grows with the load; the process time
much less. Along expert trajectories with failures (evaluation.rearrange.trajectory_states),
7 runs of the same 100 decisions, reset not timed.
"""

import json
import time

import numpy as np

from neuroplanner.evaluation import rearrange as R
from neuroplanner.online.rearrange import load_rearrange_planner
from neuroplanner.world.domain import Domain

pl = load_rearrange_planner("models/rearrange")
b = R.PlannerPolicy(pl, "x").bound
for n in (16, 128):
    g = R.SWEEP_GRID[n]
    eps = R.trajectory_states(n, g, 100, 0)
    wall, cpu = [], []
    for _ in range(7):
        w = c = 0.0
        for task, states in eps:
            pol = b(Domain(g))
            pol.reset(task)
            for s in states:
                t0, c0 = time.perf_counter(), time.process_time()
                pol.act(s)
                w += time.perf_counter() - t0
                c += time.process_time() - c0
        wall.append(w / 100 * 1e3)
        cpu.append(c / 100 * 1e3)
    import os

    print(
        json.dumps(
            {
                "n": n,
                "grid": g,
                "runs": 7,
                "decisions": 100,
                "wall_ms_median": round(float(np.median(wall)), 3),
                "wall_ms_minmax": [round(min(wall), 3), round(max(wall), 3)],
                "cpu_ms_median": round(float(np.median(cpu)), 3),
                "cpu_ms_minmax": [round(min(cpu), 3), round(max(cpu), 3)],
                "load": os.getloadavg()[0],
            }
        )
    )
