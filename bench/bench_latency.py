"""Per-decision latency at batch 1 on the CPU, side by side, and batched throughput.

Planners: our network through the stepping API (Planner.act, shield on, everything a caller
pays), the bare torch step, the ONNX export under onnxruntime, pyperplan replanning from the
current state on the full 10x10 grid, and the expert. Run: python bench/bench_latency.py [RUN]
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


def _stats(us: np.ndarray) -> dict:
    return {
        "median_us": round(float(np.median(us)), 1),
        "p99_us": round(float(np.percentile(us, 99)), 1),
        "n": int(len(us)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", default="models/swap-memory", help="checkpoint to time")
    ap.add_argument("--decisions", type=int, default=2000)
    ap.add_argument("--pyperplan", type=int, default=20, help="pyperplan decisions to time")
    args = ap.parse_args()
    torch.set_num_threads(1)
    obs = _observations(args.decisions)
    res: dict[str, dict] = {}

    planner = load_planner(args.run)
    planner.act(obs[0][0])
    res["network (Planner.act, shield on)"] = _stats(_time(lambda o: planner.act(o[0]), obs))

    model = planner.model
    xs = [torch.from_numpy(planner.encoding.encode_obs(o[0][None])) for o in obs]
    state = [model.initial_state(1)]

    def bare(x: torch.Tensor) -> None:
        with torch.no_grad():
            _, state[0] = model.step(x, state[0])

    res["network (bare torch step)"] = _stats(_time(bare, xs))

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
            out = sess.run(None, dict(zip(names, [x.numpy(), *st], strict=True)))
            st = out[n_heads:]

        res["network (onnxruntime step)"] = _stats(_time(onnx_step, xs))
    except ImportError:
        pass

    ex = Expert(Domain())
    ex.reset(obs[0][2])
    res["expert"] = _stats(_time(lambda o: (ex.reset(o[2]), ex.act(o[1])), obs))

    try:
        from neuroplanner.baselines.replan import plan

        work = Path(tempfile.mkdtemp())
        items = obs[: args.pyperplan]
        res["pyperplan replanning (GBFS h_FF)"] = _stats(
            _time(lambda o: plan(Domain(), o[1], o[2].goal, work), items)
        )
    except ImportError:
        pass

    big = load_planner(args.run, batch=1024)
    env = CubeSwap()
    rows = np.stack([env.reset(seed=i)[0] for i in range(1024)])  # 1024 episodes' first steps
    t = time.perf_counter()
    for _ in range(20):
        big.reset()  # a first observation is only valid right after reset()
        big.act_batch(rows)
    res["throughput"] = {
        "batch": 1024,
        "decisions_per_s": round(20 * 1024 / (time.perf_counter() - t)),
    }

    net = res["network (Planner.act, shield on)"]["median_us"]
    if "pyperplan replanning (GBFS h_FF)" in res:
        res["speedup_vs_pyperplan"] = {
            "x": round(res["pyperplan replanning (GBFS h_FF)"]["median_us"] / net)
        }
    print(json.dumps(res, indent=2))
    for k, v in res.items():
        print(f"{k:38s} {v}")


if __name__ == "__main__":
    main()
