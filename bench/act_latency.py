"""Median ``Planner.act`` latency (shield on, batch 1) over 3 x 3,000 observations of expert
rollouts at p 0.3, resetting at each episode start: ``python bench/act_latency.py [MODEL]``.

Run it with ``PYTHONPATH`` set to two source trees in turn (e.g. this branch and main) to
compare them on the same machine state; it prints the median in microseconds.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

from neuroplanner.online.planner import load_planner
from neuroplanner.world.domain import FailureModel
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.expert import Expert


def observations(n: int = 3000) -> list[np.ndarray]:
    env, obs, ep = CubeSwap(p=0.3), [], 0
    while len(obs) < n:
        o, _ = env.reset(seed=ep, options={"failures": FailureModel(0.3)})
        ex = Expert(env.domain)
        ex.reset(env.task)
        done = False
        while not done:
            obs.append(o.copy())
            o, _, term, trunc, _ = env.step(ex.act(env.state))
            done = term or trunc
        ep += 1
    return obs


def main() -> None:
    torch.set_num_threads(1)
    obs = observations()
    planner = load_planner(sys.argv[1] if len(sys.argv) > 1 else "models/swap-memory")
    first = [bool(o[-1] != -1) for o in obs]
    ts = []
    for _ in range(3):
        for o, f in zip(obs, first, strict=True):
            if f:
                planner.reset()
            t = time.perf_counter_ns()
            planner.act(o)
            ts.append(time.perf_counter_ns() - t)
    print(f"{np.median(ts) / 1e3:.1f}")


if __name__ == "__main__":
    main()
