"""Is the reward reachable by random exploration? Random and expert episodes through rl_ready.

For each world of ``bench_rl.WORLDS``: ``--episodes`` episodes of a uniformly random flat
action, of a random *applicable* action (the action mask, what ``MaskablePPO`` samples from
at the start of training) and of the optimal expert; mean episode length, mean shaped return
(potential ``cost``, gamma 0.99) and the number solved. Seeds from 1,000,000 (test seeds).

Run:  python bench/rl_random.py --episodes 300 --out out/rl-random.json
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from bench_rl import TEST_SEED, WORLDS, _cpu_model

from neuroplanner.io import write_json
from neuroplanner.world.rearrange import expert_action
from neuroplanner.world.wrappers import rl_ready


def episodes(env: gym.Env, who: str, n: int, rng: np.random.Generator) -> dict[str, Any]:
    """``n`` episodes of ``who`` (``flat``, ``masked`` or ``expert``) on the wrapped ``env``."""
    inner, index = env.unwrapped, env.get_wrapper_attr("index")
    lengths, returns, solved = [], [], 0
    for e in range(n):
        _, info = env.reset(seed=TEST_SEED + e)
        done, ret, length = False, 0.0, 0
        while not done:
            if who == "flat":
                a = int(rng.integers(env.action_space.n))  # type: ignore[attr-defined]
            elif who == "masked":
                a = int(rng.choice(np.flatnonzero(info["action_mask"])))
            else:
                a = index(expert_action(inner.domain, inner.task, inner.state))  # type: ignore[attr-defined]
            _, r, term, trunc, info = env.step(a)
            ret, length, done = ret + float(r), length + 1, term or trunc
        lengths.append(length)
        returns.append(ret)
        solved += bool(info["is_success"])
    return {
        "policy": who,
        "episodes": n,
        "mean_length": round(float(np.mean(lengths)), 2),
        "mean_shaped_return": round(float(np.mean(returns)), 4),
        "solved": solved,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--p", type=float, default=0.2)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    rows = []
    for world, (env_id, kwargs) in WORLDS.items():
        env = rl_ready(gym.make(env_id, **kwargs, p=a.p), shaping="cost", gamma=0.99)
        for who in ("flat", "masked", "expert"):
            row = {"world": world, **episodes(env, who, a.episodes, np.random.default_rng(0))}
            print(row, flush=True)
            rows.append(row)
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    write_json(a.out, {"rows": rows, "p": a.p, "cpu": _cpu_model(), "date": date})


if __name__ == "__main__":
    main()
