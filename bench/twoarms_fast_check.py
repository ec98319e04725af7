"""The two-arm policy's fast path (docs/two-arms.md, the 1,000-episode section): three checks.

``options``: the array-built option rows against the plain loops (``tests/twoarms_reference.py``)
in every state of expert episodes, both arms, the other arm waiting or doing any of its first
40 options. ``cpu``: CPU and wall per learned N 64, G 16, split 0.5 episode (seeds 50,000 on;
run it with ``PYTHONPATH`` at an older ``src`` to time that). ``stacking``: one forward over
many option sets stacked against one per set (why the evaluation stays one episode at a time).

Run: PYTHONPATH=src python bench/twoarms_fast_check.py options|cpu|stacking
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch

from neuroplanner.online.twoarms import load_twoarms_planner
from neuroplanner.world.harness import run_episode
from neuroplanner.world.rearrange import random_task
from neuroplanner.world.twoarms import TwoArmExpert, TwoArmsEnv, random_state
from neuroplanner.world.twoarms.features import options

CELLS = [(2, 10, 0.6, 0.45, 0.05, 30), (4, 10, 0.5, 0.2, 0.05, 30), (8, 10, 0.7, 0.45, 0.05, 20)]
CELLS += [(16, 10, 0.6, 0.2, 0.05, 10), (64, 16, 0.5, 0.2, 0.05, 3), (64, 16, 0.7, 0.45, 0.05, 2)]
CELLS += [(30, 8, 0.6, 0.2, 0.05, 5)]


def check_options() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from twoarms_reference import reference_options

    checked = 0
    for n, g, split, p, q, eps in CELLS:
        env = TwoArmsEnv(cubes=n, grid=g, split=split, p=p, q=q)
        for i in range(eps):
            rec = run_episode(env, TwoArmExpert(env.domain), seed=7000 + i, keep=True)
            for st in rec.states:
                for arm in (0, 1):
                    others = reference_options(env.domain, rec.task, st, 1 - arm, None).actions
                    for other in [None, *others[:40]]:
                        ref = reference_options(env.domain, rec.task, st, arm, other)
                        new = options(env.domain, rec.task, st, arm, other)
                        assert ref.actions == new.actions, (n, i, arm, other)
                        assert np.array_equal(ref.features, new.features), (n, i, arm, other)
                        checked += 1
    print(f"identical on {checked} option sets")


def check_cpu() -> None:
    for p, q in ((0.0, 0.0), (0.45, 0.05)):
        env = TwoArmsEnv(cubes=64, grid=16, split=0.5, p=p, q=q)
        pol = load_twoarms_planner("two-arms", env.domain)
        t, w = time.process_time(), time.perf_counter()
        recs = [run_episode(env, pol, seed=50_000 + i) for i in range(5)]
        cpu, wall = (time.process_time() - t) / 5, (time.perf_counter() - w) / 5
        steps = [r.steps for r in recs]
        print(f"N 64 G 16 p {p} q {q}: {cpu:.3f} CPU s, {wall:.3f} wall s per episode, {steps}")


def check_stacking() -> None:
    env = TwoArmsEnv(cubes=20, grid=10, split=0.6)
    net = load_twoarms_planner("two-arms", env.domain).net
    rng = np.random.default_rng(1)
    sets = []
    for _ in range(200):
        task = random_task(env.domain.table, 20, rng)
        state = random_state(env.domain, 20, rng)
        sets.append(options(env.domain, task, state, int(rng.integers(2)), None))
    with torch.no_grad():
        alone = [
            net(
                torch.from_numpy(o.features)[None], torch.ones(1, len(o.actions), dtype=torch.bool)
            )[0][0].numpy()
            for o in sets
        ]
        x = torch.from_numpy(np.concatenate([o.features for o in sets]))[None]
        stacked = net(x, torch.ones(x.shape[:2], dtype=torch.bool))[0][0].numpy()
    flat = np.concatenate(alone)
    ties = 0
    for o, lg in zip(sets, alone, strict=True):
        _, group = np.unique(o.features, axis=0, return_inverse=True)
        ties += sum(len(set(lg[group.ravel() == u].tolist())) > 1 for u in np.unique(group))
    ends = np.cumsum([len(o.actions) for o in sets])[:-1]
    flips = sum(
        int(np.argmax(a)) != int(np.argmax(s))
        for a, s in zip(alone, np.split(stacked, ends), strict=True)
    )
    print(
        f"{len(flat)} rows, {int((flat != stacked).sum())} logits differ stacked (max "
        f"{float(np.abs(flat - stacked).max()):.2g}); {ties} groups of equal-bit rows with "
        f"unequal logits in one set; {flips} of {len(sets)} argmaxes change stacked"
    )


if __name__ == "__main__":
    {"options": check_options, "cpu": check_cpu, "stacking": check_stacking}[sys.argv[1]]()
