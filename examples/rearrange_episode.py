"""Run the optimal expert in ``neuroplanner/Rearrange-v0`` under failures and disturbances,
print the listing and write the episode as a GIF (and its first failure as a PNG strip).

Run: python examples/rearrange_episode.py [OUT_DIR]   (default: out/examples)
"""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import neuroplanner  # noqa: F401 - registers the environments
from neuroplanner.online.loop import run_episode
from neuroplanner.world.rearrange_env import ExpertPolicy
from neuroplanner.world.render import episode_frames, listing, write_gif

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples")
env = gym.make("neuroplanner/Rearrange-v0", cubes=8, grid=6, p=0.3, q=0.05).unwrapped
ep = run_episode(ExpertPolicy(env.domain), env, seed=5)  # any object with reset(task)/act(state)
print(listing(ep.actions, ep.failed))
print(f"solved: {ep.success}, steps: {ep.steps}, optimal without failures: {ep.expert_cost + 1}")

frames = episode_frames(env.domain, ep.task, ep.states, ep.actions, ep.failed, ep.disturbed)
write_gif(frames, out / "rearrange-episode.gif")
t = next(i for i, f in enumerate(ep.failed) if f) + 1  # the frame after the first failure
Image.fromarray(np.concatenate([frames[0], frames[t], frames[t + 1]], 1)).save(
    out / "rearrange-frames.png"
)
print(f"wrote {out}/rearrange-episode.gif ({len(frames)} frames) and rearrange-frames.png")
