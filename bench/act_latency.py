"""Median ``Planner.act`` latency (shield on, batch 1) over 3 x 3,000 observations of expert
rollouts at p 0.3, resetting at each episode start: ``python bench/act_latency.py [MODEL]
[--no-checks]``; it prints the median in microseconds.

``--no-checks`` measures the same planner with the observation checks of
:mod:`neuroplanner.world.observation` and the episode-boundary check switched off (the row is
only converted to float32, as before they existed): run both in turn to see what they cost.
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
    args = [a for a in sys.argv[1:] if a != "--no-checks"]
    planner = load_planner(args[0] if args else "models/swap-memory")
    if "--no-checks" in sys.argv:
        from neuroplanner.world import observation

        def unchecked(enc: object, o: object) -> tuple[np.ndarray, list[float]]:
            row = np.asarray(o, dtype=np.float32)
            return row, row.tolist()

        observation.checked_row = unchecked  # type: ignore[assignment]
        planner._advance = lambda obs, rows: None  # type: ignore[method-assign]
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
