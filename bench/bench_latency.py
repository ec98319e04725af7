"""Per-decision latency at batch 1 on the CPU, side by side, and batched throughput.

Planners: the network through the stepping API (Planner.act, shield on, everything a caller
pays), the bare torch step, the ONNX export under onnxruntime, pyperplan replanning from the
current state on the full 10x10 grid, and the expert. Each of ``--runs`` runs times every
planner once (median over its decisions); the figures are the median and min-max of those
per-run medians, and the 50 us target counts as met only if the worst run meets it.
Run: python bench/bench_latency.py [RUN] [--runs 5]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neuroplanner.online.planner import load_planner
from neuroplanner.timing import Timing, claim, describe, machine
from neuroplanner.world.domain import Domain, FailureModel
from neuroplanner.world.env import CubeSwap
from neuroplanner.world.expert import Expert


def _observations(n: int, seed: int = 0) -> list[tuple[np.ndarray, object, object]]:
    """(obs, state, task) along expert rollouts: the states a planner really meets."""
    env, out, ep = CubeSwap(p=0.3), [], 0
    while len(out) < n:
        obs, _ = env.reset(seed=seed + ep, options={"failures": FailureModel(0.3)})
        ex = Expert(env.domain)
        ex.reset(env.task)
        done = False
        while not done and len(out) < n:
            out.append((obs.copy(), env.state, env.task))
            obs, _, term, trunc, _ = env.step(ex.act(env.state))
            done = term or trunc
        ep += 1
    return out


def _time(fn: Callable[[Any], object], items: Sequence[Any], repeat: int = 1) -> np.ndarray:
    ts = []
    for _ in range(repeat):
        for it in items:
            t = time.perf_counter_ns()
            fn(it)
            ts.append(time.perf_counter_ns() - t)
    return np.asarray(ts) / 1e3  # microseconds


def _planners(args: argparse.Namespace, obs: list) -> dict[str, tuple]:
    """Name -> (decision function, the items it is timed on), set up once."""
    out: dict[str, tuple] = {}
    planner = load_planner(args.run)
    planner.act(obs[0][0])
    out["network (Planner.act, shield on)"] = (lambda o: planner.act(o[0]), obs)

    model = planner.model
    xs = [torch.from_numpy(planner.encoding.encode_obs(o[0][None])) for o in obs]
    state = [model.initial_state(1)]

    def bare(x: torch.Tensor) -> None:
        with torch.no_grad():
            _, state[0] = model.step(x, state[0])

    out["network (bare torch step)"] = (bare, xs)
    try:
        import onnxruntime as ort

        from neuroplanner.online.export import export_onnx, state_names

        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "m.onnx"
            export_onnx(Path(args.run), path)
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = 1
            sess = ort.InferenceSession(str(path), opts)
        names = ["obs", *state_names(model)]
        st = [s.numpy() for s in model.initial_state(1)]
        n_heads = len(model.cfg.heads)

        def onnx_step(x: torch.Tensor) -> None:
            nonlocal st
            res = sess.run(None, dict(zip(names, [x.numpy(), *st], strict=True)))
            st = res[n_heads:]

        out["network (onnxruntime step)"] = (onnx_step, xs)
    except ImportError:
        pass
    ex = Expert(Domain())
    ex.reset(obs[0][2])
    out["expert"] = (lambda o: (ex.reset(o[2]), ex.act(o[1])), obs)
    try:
        from neuroplanner.baselines.replan import plan

        work = Path(tempfile.mkdtemp())
        out[PYPERPLAN] = (lambda o: plan(Domain(), o[1], o[2].goal, work), obs[: args.pyperplan])
    except ImportError:
        pass
    return out


PYPERPLAN = "pyperplan replanning (GBFS h_FF)"
ACT = "network (Planner.act, shield on)"
TARGET_US = 50.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", default="models/swap-memory", help="checkpoint to time")
    ap.add_argument("--decisions", type=int, default=2000)
    ap.add_argument("--pyperplan", type=int, default=20, help="pyperplan decisions to time")
    ap.add_argument("--runs", type=int, default=5, help="repetitions (at least 5 for a claim)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    before = machine()
    obs = _observations(args.decisions)
    planners = _planners(args, obs)
    big = load_planner(args.run, batch=1024)
    env = CubeSwap()
    rows = np.stack([env.reset(seed=i)[0] for i in range(1024)])  # 1024 episodes' first steps
    medians: dict[str, list[float]] = {k: [] for k in planners}
    p99: dict[str, list[float]] = {k: [] for k in planners}
    speed, speedup = [], []
    for _ in range(args.runs):  # every planner once per run, so load hits them alike
        for name, (fn, items) in planners.items():
            us = _time(fn, items)
            medians[name].append(float(np.median(us)))
            p99[name].append(float(np.percentile(us, 99)))
        t = time.perf_counter()
        for _ in range(20):
            big.reset()  # a first observation is only valid right after reset()
            big.act_batch(rows)
        speed.append(20 * 1024 / (time.perf_counter() - t))
        if PYPERPLAN in medians:
            speedup.append(medians[PYPERPLAN][-1] / medians[ACT][-1])
    after = machine()
    timings = {k: Timing(tuple(v), "us") for k, v in medians.items()}
    res: dict = {
        "machine_before": before,
        "machine_after": after,
        "runs": args.runs,
        "median_us_per_run": {k: t.to_dict() for k, t in timings.items()},
        "p99_us_worst_run": {k: round(max(v), 1) for k, v in p99.items()},
        "throughput_decisions_per_s": Timing(tuple(speed), "/s", True).to_dict(),
    }
    if speedup:
        res["speedup_vs_pyperplan"] = Timing(tuple(speedup), "x", True).to_dict()
    print(json.dumps(res, indent=2))
    print(f"machine: {describe(before)} before, load {' '.join(map(str, after['load']))} after")
    for k, t in timings.items():
        print(f"{k:38s} {t}")
    print(f"{'throughput at batch 1024':38s} {Timing(tuple(speed), 'decisions/s', True)}")
    if speedup:
        print(f"{'speed-up over pyperplan':38s} {Timing(tuple(speedup), 'x', True)}")
    print(claim("Planner.act median latency", timings[ACT], TARGET_US))


if __name__ == "__main__":
    main()
