"""Train PPO (Stable-Baselines3 / sb3-contrib) on the cube swap from reward, then test it.

    pip install "neuroplanner[rl]"
    python examples/sb3_ppo.py     # 60,000 steps (98 % in docs/rl.md); STEPS=N for another budget

The world as shipped takes a Dict action and shows the task at reset only; ``rl_ready`` gives
the flat Discrete action with its mask, the task in every observation and potential-based
shaping (``F = gamma * phi(s') - phi(s)``, which keeps the optimal policy). ``MaskablePPO``
samples only applicable actions, and the policy is ``CellNet``: one small network shared by
every cell, so "place the held cube on its goal" is learnt once for all 100 cells.
"""

import os

import gymnasium as gym
import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.env_util import make_vec_env

import neuroplanner
from neuroplanner.networks.cells import cell_policy
from neuroplanner.world.wrappers import rl_ready

STEPS = int(os.environ.get("STEPS", 60_000))
torch.set_num_threads(1)


def make() -> gym.Env:  # failures with probability 0.2; at most 60 primitives per episode
    return rl_ready(gym.make(neuroplanner.ENV_ID, p=0.2, max_steps=60), shaping="cost")


policy = cell_policy(MaskableActorCriticPolicy, n=2, g=10)
model = MaskablePPO(policy, make_vec_env(make, n_envs=8, seed=0), n_steps=256, seed=0)
model.learn(STEPS)

env, solved = make(), 0
for episode in range(200):
    obs, info = env.reset(seed=1_000_000 + episode)  # test seeds, disjoint from training's
    done = False
    while not done:
        mask = info["action_mask"]
        action, _ = model.predict(obs, deterministic=True, action_masks=mask)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    solved += info["is_success"]
print(f"MaskablePPO after {STEPS} steps: {solved} of 200 swaps solved (p = 0.2)")
