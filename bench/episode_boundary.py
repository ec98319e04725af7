"""Episodes played through ``Planner.act`` without ``reset()`` between them: the planner sees
the temp cell of each new first observation and starts the new episode itself.
``python bench/episode_boundary.py [EPISODES] [MODEL]`` prints how many were solved."""

from __future__ import annotations

import sys

import torch

from neuroplanner.online.planner import load_planner
from neuroplanner.world.domain import FailureModel
from neuroplanner.world.env import CubeSwap


def main() -> None:
    torch.set_num_threads(1)
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    planner = load_planner(sys.argv[2] if len(sys.argv) > 2 else "models/swap-memory")
    env, solved = CubeSwap(p=0.2, max_steps=200), 0
    for ep in range(n):  # no planner.reset() anywhere
        obs, _ = env.reset(seed=20_000 + ep, options={"failures": FailureModel(0.2)})
        while True:
            obs, _, term, trunc, info = env.step(planner.act(obs))
            if term or trunc:
                solved += bool(term and info["solved"])
                break
    print(f"{solved} of {n} episodes solved without reset() between them")


if __name__ == "__main__":
    main()
