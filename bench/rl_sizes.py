"""The RL research question: a RelCellNet trained from reward at N <= 4, tested at N 16 and 64.

Loads the net ``bench/bench_rl.py --policy relcells --save DIR`` wrote and plays it greedily,
masked, in ``Rearrange-v0`` through ``world.cell_wrappers.rl_cells`` (no shaping: success is
the world's own), ``--episodes`` per condition, episode ``e`` seeded ``7,000,000 + e`` (the
rearrangement harness's ``EVAL_SEED``; training seeds its 8 sub-envs 0..7). Conditions are
those the imitation model is tested on (docs/rearrange-cli.md): N 16 on G 10 and N 64 on G 16,
q 0.05, p 0.2 and 0.45; the budget is the world's 20 N + 100. Episodes run in lockstep,
``--batch`` at a time, one forward pass per step for all of them.

Run:  nice -n 10 python bench/rl_sizes.py --net out/rl-mix-net --episodes 1000 --out X.json
Target (issue 21): >= 99 % at N 16 and >= 95 % at N 64, p 0.2.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from safetensors.torch import load_file

from neuroplanner.evaluation.rollout import wilson
from neuroplanner.io import read_json, write_json
from neuroplanner.networks.cells import RelCellNet
from neuroplanner.world.cell_wrappers import CHANNELS, rl_cells
from neuroplanner.world.rearrange_env import ENV_ID as REARRANGE

EVAL_SEED = 7_000_000
CONDITIONS = ("16:10:0.2:0.05", "64:16:0.2:0.05", "16:10:0.45:0.05", "64:16:0.45:0.05")


def load_net(run: Path) -> RelCellNet:
    """The RelCellNet of ``run`` (its grid is free: ``g`` only sizes SB3's latent)."""
    config: Any = read_json(run / "config.json")
    if list(config["channels"]) != list(CHANNELS):
        raise SystemExit(f"{run} was trained on other channels: {config['channels']}")
    net = RelCellNet(g=1, channels=len(CHANNELS), width=int(config["width"]))
    net.load_state_dict(load_file(str(run / "net.safetensors")))
    return net.eval()


def play(net: RelCellNet, n: int, g: int, p: float, q: float, episodes: int, batch: int) -> dict:
    """Greedy masked episodes in lockstep; success, its 95 % Wilson interval, mean length."""
    envs = [rl_cells(gym.make(REARRANGE, cubes=n, grid=g, p=p, q=q)) for _ in range(batch)]
    obs: list[Any] = [None] * batch
    masks: list[Any] = [None] * batch
    episode = [-1] * batch
    started, solved, quit, lengths = 0, 0, 0, []
    steps = [0] * batch

    def start(k: int) -> None:
        nonlocal started
        episode[k] = started
        if started < episodes:
            obs[k], info = envs[k].reset(seed=EVAL_SEED + started)
            masks[k], steps[k] = info["action_mask"], 0
        started += 1

    for k in range(batch):
        start(k)
    t0, c0 = time.time(), _cpu_s()
    while True:
        live = [k for k in range(batch) if episode[k] < episodes]
        if not live:
            break
        x = torch.as_tensor(np.stack([obs[k] for k in live]))
        with torch.no_grad():
            logits = net.forward_actor(x)
        m = torch.as_tensor(np.stack([masks[k] for k in live]))
        actions = logits.masked_fill(~m, -torch.inf).argmax(-1).tolist()
        for k, a in zip(live, actions, strict=True):
            obs[k], _, term, trunc, info = envs[k].step(a)
            masks[k] = info["action_mask"]
            steps[k] += 1
            if term or trunc:
                solved += bool(info["is_success"])
                quit += bool(term and not info["is_success"])  # Done on an unsolved table
                lengths.append(steps[k])
                start(k)
    lo, hi = wilson(solved, episodes)
    return {
        "n_cubes": n,
        "grid": g,
        "p": p,
        "q": q,
        "episodes": episodes,
        "solved": solved,
        "success": round(100 * solved / episodes, 3),
        "ci95": [round(lo, 3), round(hi, 3)],
        "quit": quit,  # the rest of the failures ran out of the step budget
        "mean_steps": round(float(np.mean(lengths)), 2),
        "wall_s": round(time.time() - t0, 1),
        "cpu_s": round(_cpu_s() - c0, 1),
    }


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--net", type=Path, required=True, help="bench_rl.py --save DIR")
    ap.add_argument("--conditions", nargs="+", default=list(CONDITIONS), metavar="N:G:P:Q")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=50, help="episodes in lockstep")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    torch.set_num_threads(1)
    net = load_net(a.net)
    load0, rows = os.getloadavg(), []
    trained: Any = read_json(a.net / "config.json")
    for cond in a.conditions:
        n, g, p, q = cond.split(":")
        row = play(net, int(n), int(g), float(p), float(q), a.episodes, a.batch)
        print(row, flush=True)
        rows.append(row)
        write_json(
            a.out,
            {
                "command": "python bench/rl_sizes.py " + " ".join(sys.argv[1:]),
                "net": str(a.net),
                "trained": {k: trained[k] for k in ("command", "world", "seed", "curve")},
                "eval_seeds_from": EVAL_SEED,
                "rows": rows,
                "load_start": [round(x, 2) for x in load0],
                "load_end": [round(x, 2) for x in os.getloadavg()],
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            },
        )


if __name__ == "__main__":
    main()
