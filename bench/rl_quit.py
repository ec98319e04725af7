"""Is quitting a local optimum of the shaped N 4 rearrangement? Shaped returns of three policies.

The ``cost`` shaping pays ``gamma * phi(s') - phi(s)`` a step. SB3's ``ep_rew_mean`` is the
undiscounted sum; PPO maximises the discounted one. On one set of N 4 starts (G 10, p 0.2,
``rl_cells``, the RL recipe's training env) this plays, per ``gamma``: *quit* (``Done`` at
once), *wander* (a uniformly random applicable action other than ``Done`` until the last step
of the 20 N + 100 budget, then ``Done``: an episode that fails as late as it can) and the
*expert*, and prints each one's mean undiscounted and discounted shaped return and
``-phi(s0)``. Seeds 0..episodes-1 (training's range); no torch.

Run:  python bench/rl_quit.py --episodes 200 --out X.json
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from neuroplanner.io import write_json
from neuroplanner.world.cell_wrappers import rl_cells
from neuroplanner.world.rearrange import expert_action
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE
from neuroplanner.world.wrappers import potential


def episode(policy: str, gamma: float, seed: int, n: int) -> tuple[float, float, float, int]:
    """(undiscounted, discounted shaped return, -phi(s0), length) of one episode."""
    env = rl_cells(gym.make(REARRANGE, cubes=n, p=0.2), shaping="cost", gamma=gamma)
    obs, info = env.reset(seed=seed)
    inner: Any = env.unwrapped
    phi0 = potential(inner.domain, inner.task, inner.state, "cost")
    rng = np.random.default_rng(seed)
    done, t, total, disc = False, 0, 0.0, 0.0
    budget = int(inner.max_steps)
    while not done:
        mask = info["action_mask"]
        if policy == "quit" or (policy == "wander" and t == budget - 1):
            a = len(mask) - 1
        elif policy == "wander":
            a = int(rng.choice(np.flatnonzero(mask[:-1])))
        else:
            a = env.get_wrapper_attr("index")(expert_action(inner.domain, inner.task, inner.state))
        obs, r, term, trunc, info = env.step(a)
        total += float(r)
        disc += gamma**t * float(r)
        t += 1
        done = term or trunc
    return total, disc, -phi0, t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--cubes", type=int, default=4)
    ap.add_argument("--gammas", type=float, nargs="+", default=[0.99, 0.999])
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    rows = []
    for gamma in a.gammas:
        for policy in ("quit", "wander", "expert"):
            runs = [episode(policy, gamma, s, a.cubes) for s in range(a.episodes)]
            row = {
                "gamma": gamma,
                "policy": policy,
                "undiscounted": round(statistics.mean(r[0] for r in runs), 4),
                "discounted": round(statistics.mean(r[1] for r in runs), 4),
                "minus_phi0": round(statistics.mean(r[2] for r in runs), 4),
                "max_gap": round(max(abs(r[1] - r[2]) for r in runs), 6),
                "length": round(statistics.mean(r[3] for r in runs), 1),
            }
            print(row, flush=True)
            rows.append(row)
    write_json(
        a.out,
        {
            "command": "python bench/rl_quit.py " + " ".join(sys.argv[1:]),
            "cubes": a.cubes,
            "episodes": a.episodes,
            "rows": rows,
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        },
    )


if __name__ == "__main__":
    main()
