"""Train Stable-Baselines3 PPO on the cube swap from reward, then measure its success rate.

    pip install "neuroplanner[rl]"
    python examples/sb3_ppo.py            # 200k steps; STEPS=1000000 for the full budget

The world as shipped takes a Dict action and shows the task at reset only; ``rl_ready`` gives
the flat Discrete action, the task in every observation and the potential-based shaping
(``F = gamma * phi(s') - phi(s)``, which keeps the optimal policy) that PPO needs here.
"""

import os

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import neuroplanner
from neuroplanner.world.wrappers import rl_ready

STEPS = int(os.environ.get("STEPS", 200_000))


def make() -> gym.Env:  # failures with probability 0.2; at most 60 primitives per episode
    return rl_ready(gym.make(neuroplanner.ENV_ID, p=0.2, max_steps=60), shaping="cost")


venv = make_vec_env(make, n_envs=8, seed=0)
model = PPO("MlpPolicy", venv, seed=0, n_steps=256, policy_kwargs={"net_arch": [256, 256]})
model.learn(STEPS)

env, solved = make(), 0
for episode in range(200):
    obs, info = env.reset(seed=1_000_000 + episode)  # test seeds, disjoint from training's
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    solved += info["is_success"]
print(f"PPO after {STEPS} steps: {solved} of 200 swaps solved (p = 0.2)")
