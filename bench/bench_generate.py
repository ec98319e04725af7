"""Dataset generation speed: the vectorised generator against a plain per-step Python loop.

Both produce the same padded arrays for the same kind of episodes (discrete 10x10, p 0.2,
maxlen 30); the loop runs the scalar expert and domain one step at a time. Pinned to one core.
Each of ``--repeats`` runs times both once (so load hits them alike); the figures are the median
and min-max over the runs, the speed-up per run, and a target counts as met only where the
worst run meets it (``neuroplanner.timing``).
Run: python bench/bench_generate.py [--episodes N] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from neuroplanner.data.dataset import episodes_to_arrays
from neuroplanner.data.simulate import simulate_swap
from neuroplanner.timing import Timing, claim, describe, machine
from neuroplanner.world.domain import (
    AttemptTracker,
    Domain,
    FailureModel,
    Primitive,
    Task,
    random_swap_task,
)
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import Episode, Expert


def vectorised(n: int, seed: int) -> tuple[int, float]:
    t = time.perf_counter()
    out = simulate_swap(Domain(10), n, 0.2, 30, np.random.default_rng(seed))
    return int(out["mask"].sum()), time.perf_counter() - t


def _loop_episode(
    dom: Domain, task: Task, failures: FailureModel, rng: np.random.Generator, max_steps: int
) -> Episode:
    """The plain per-step Python loop the figure was measured against: the scalar expert and
    domain, nothing else (``run_expert`` makes the same episode through the harness's loop and
    the Gymnasium env, with its checks and observations; ``tests/test_expert.py`` holds the
    two equal)."""
    expert = Expert(dom)
    expert.reset(task)
    state, tracker = task.initial_state, AttemptTracker()
    ep = Episode(task, [], [], [], [])
    for t in range(max_steps):
        action = expert.act(state)
        ep.states.append(state)
        ep.actions.append(action)
        ep.moves.append(expert.move)
        if action.kind is Primitive.DONE:
            ep.failed.append(False)
            break
        att = tracker.next(t, action)
        fail = failures.fails(att, rng)
        tracker.record(att, fail)
        ep.failed.append(fail)
        state = dom.apply_failed(state, action, rng) if fail else dom.apply(state, action)
    return ep


def plain_loop(n: int, seed: int) -> tuple[int, float]:
    dom, rng = Domain(10), np.random.default_rng(seed)
    t = time.perf_counter()
    eps = [
        _loop_episode(dom, random_swap_task(dom, rng), FailureModel(0.2), rng, 30) for _ in range(n)
    ]
    out = episodes_to_arrays(eps, Encoding(dom), 30)
    return int(out["mask"].sum()), time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200_000, help="vectorised episodes per run")
    ap.add_argument("--loop-episodes", type=int, default=5_000, help="plain-loop episodes")
    ap.add_argument("--repeats", type=int, default=5, help="runs (at least 5 for a claim)")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    before = machine()
    vec_rates, loop_rates = [], []
    for s in range(args.repeats):  # both once per run, so load hits them alike
        steps, t = vectorised(args.episodes, s)
        vec_rates.append(steps / t)
        steps, t = plain_loop(args.loop_episodes, s)
        loop_rates.append(steps / t)
    after = machine()
    vec = Timing(tuple(vec_rates), "timesteps/s", True)
    loop = Timing(tuple(loop_rates), "timesteps/s", True)
    ratio = Timing(tuple(v / w for v, w in zip(vec_rates, loop_rates, strict=True)), "x", True)
    res = {
        "machine_before": before,
        "machine_after": after,
        "vectorised_timesteps_per_s": vec.to_dict(),
        "plain_loop_timesteps_per_s": loop.to_dict(),
        "speedup": ratio.to_dict(),
        "episodes": args.episodes,
        "loop_episodes": args.loop_episodes,
        "cores_used": 1,
    }
    print(json.dumps(res, indent=2))
    print(f"machine: {describe(before)} before, load {' '.join(map(str, after['load']))} after")
    print(f"vectorised {vec}")
    print(f"plain loop {loop}")
    print(claim("vectorised generation", vec, 1e6))
    print(claim("speed-up over the plain loop", ratio, 10.0))


if __name__ == "__main__":
    main()
