"""The RL benchmark: Stable-Baselines3 PPO with the shipped wrappers, success against steps.

One run trains PPO (``MlpPolicy``, 8 environments in one process) on one world through
:func:`neuroplanner.world.wrappers.rl_ready` and, every ``--eval-every`` environment steps,
plays ``--episodes`` test episodes greedily (seeds from 1,000,000 on, disjoint from training's)
and records the success rate, the environment steps and the wall and CPU seconds so far.

Worlds: ``swap`` (CubeSwap-v0, G 10, at most 60 primitives per episode), ``rearrange2`` and
``rearrange4`` (Rearrange-v0, N 2 or 4, G 10, budget 20 N + 100). ``--p`` sets the failure
probability (default 0.2), ``--shaping`` the potential (``cost``, ``goals`` or ``none``).

Run:  nice -n 10 python bench/bench_rl.py --world swap --steps 1000000 --out out/rl-swap.json
Target (issue 21): >= 95 % success on the swap at p 0.2 within 10^6 environment steps.
Needs the ``rl`` extra (stable-baselines3). Writes one JSON: config, curve, machine, load.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import neuroplanner
from neuroplanner.io import write_json
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE
from neuroplanner.world.wrappers import rl_ready

WORLDS: dict[str, tuple[str, dict[str, Any]]] = {
    "swap": (neuroplanner.ENV_ID, {"max_steps": 60}),
    "rearrange2": (REARRANGE, {"cubes": 2}),
    "rearrange4": (REARRANGE, {"cubes": 4}),
}
TEST_SEED = 1_000_000


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def success(model: PPO, make: Any, episodes: int) -> float:
    """The greedy policy's success rate on ``episodes`` test episodes."""
    env, solved = make(), 0
    for e in range(episodes):
        obs, info = env.reset(seed=TEST_SEED + e)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        solved += bool(info["is_success"])
    return solved / episodes


class Curve(BaseCallback):
    """Success against environment steps, measured every ``every`` steps."""

    def __init__(self, make: Any, every: int, episodes: int, t0: float) -> None:
        super().__init__()
        self.make, self.every, self.episodes, self.t0 = make, every, episodes, t0
        self.points: list[dict[str, float]] = []
        self.next = every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next += self.every
            self.record()
        return True

    def record(self) -> None:
        s = success(self.model, self.make, self.episodes)  # type: ignore[arg-type]
        point = {
            "steps": self.num_timesteps,
            "success": s,
            "wall_s": round(time.time() - self.t0, 1),
            "cpu_s": round(_cpu_s(), 1),
        }
        self.points.append(point)
        print(point, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", choices=list(WORLDS), default="swap")
    ap.add_argument("--steps", type=int, default=200_000, help="environment steps in all")
    ap.add_argument("--eval-every", type=int, default=20_000)
    ap.add_argument("--episodes", type=int, default=100, help="test episodes per point")
    ap.add_argument("--p", type=float, default=0.2, help="failure probability")
    ap.add_argument("--shaping", choices=["cost", "goals", "none"], default="cost")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    torch.set_num_threads(1)
    env_id, kwargs = WORLDS[a.world]
    kwargs = {**kwargs, "p": a.p}
    shaping = None if a.shaping == "none" else a.shaping
    gamma = 0.99

    def make() -> gym.Env:
        return rl_ready(gym.make(env_id, **kwargs), shaping=shaping, gamma=gamma)

    load0, t0 = os.getloadavg(), time.time()
    venv = make_vec_env(make, n_envs=8, seed=a.seed)
    model = PPO("MlpPolicy", venv, seed=a.seed, n_steps=256, gamma=gamma, verbose=0)
    curve = Curve(make, a.eval_every, a.episodes, t0)
    model.learn(a.steps, callback=curve)
    if not curve.points or curve.points[-1]["steps"] < model.num_timesteps:
        curve.record()
    write_json(
        a.out,
        {
            "world": a.world,
            "env": env_id,
            "kwargs": kwargs,
            "shaping": a.shaping,
            "gamma": gamma,
            "seed": a.seed,
            "algorithm": "stable-baselines3 PPO MlpPolicy, n_envs 8, n_steps 256, defaults else",
            "test_episodes": a.episodes,
            "test_seeds_from": TEST_SEED,
            "curve": curve.points,
            "cpu": _cpu_model(),
            "torch_threads": 1,
            "load_start": [round(x, 2) for x in load0],
            "load_end": [round(x, 2) for x in os.getloadavg()],
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        },
    )


if __name__ == "__main__":
    main()
