"""Where a batched epoch of the §4.2.5 setup spends its time, phase by phase (CPU seconds).

K members of ``discrete-p0.2-3x50`` (3x50 LSTM, batch 4, 1800 training episodes) stacked as
in ``train_batched``; one epoch's steps timed phase by phase with this process's CPU clock
(what other jobs on a shared machine disturb least): collating the batch, the stacked LSTM
forward, heads and losses, backward, Adam, then the train and validation metric passes.
Averaged over ``--epochs``. Then one recurrent step's matrix product three ways (the median
of 5 runs of 2,000 each): the stacked ``bmm`` used here, the same against the transposed view
of the weights, and one block-diagonal product of a single wide LSTM (hidden K x 50), which
does K times the arithmetic in one kernel.
Run: python bench/studies/batched_phases.py [--seeds 5] [--epochs 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from neuroplanner.data.dataset import GenConfig, generate
from neuroplanner.data.spec import TaskSpec
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.timing import describe, machine
from neuroplanner.training.batched import _lengths, _Member, _Stack
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.tensors import to_batch

PHASES = ("collate", "lstm forward", "heads + losses", "backward", "adam", "metrics")


def _epoch(stack: _Stack, data, epoch: int, batch: int, clock: dict[str, float]) -> None:
    """``_Stack._epoch`` with a clock between its phases."""
    orders = np.stack(
        [np.random.default_rng([m.cfg.seed, epoch]).permutation(len(data)) for m in stack.members]
    )
    steps = _lengths(data.step_mask)
    for lo in range(0, orders.shape[1], batch):
        t0 = time.process_time()
        idx = torch.from_numpy(orders[:, lo : lo + batch])
        t = int(steps[idx].max())
        x = data.x[idx][:, :, :t].transpose(1, 2).contiguous()
        tg = {k: v[idx][:, :, :t].transpose(1, 2) for k, v in data.targets.items()}
        mk = {k: v[idx][:, :, :t].transpose(1, 2) for k, v in data.masks.items()}
        t1 = time.process_time()
        out = stack.forward(x, steps[idx].to(torch.int32))
        t2 = time.process_time()
        loss = stack.losses(out, tg, mk)
        t3 = time.process_time()
        stack.opt.zero_grad(set_to_none=True)
        loss.sum().backward()
        t4 = time.process_time()
        stack.opt.step()
        t5 = time.process_time()
        for name, dt in zip(PHASES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=False):
            clock[name] += dt


def _us(fn, n: int = 2000) -> float:
    """Median over 5 runs of ``fn``'s CPU time per call, in microseconds."""
    for _ in range(200):
        fn()
    runs = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        runs.append((time.process_time() - t0) / n * 1e6)
    return sorted(runs)[2]


def _products(k: int, b: int = 4, u: int = 50) -> None:
    h, w = torch.randn(k, b, u), torch.randn(k, u, 4 * u)
    w_t = torch.randn(k, 4 * u, u)
    wide_h, wide_w = torch.randn(b, k * u), torch.randn(k * u, 4 * k * u)
    print(f"one step's recurrent product, K={k}, B={b}, U={u} (CPU us per call):")
    print(f"  stacked bmm            {_us(lambda: torch.bmm(h, w)):7.1f}")
    print(f"  bmm, transposed view   {_us(lambda: torch.bmm(h, w_t.transpose(1, 2))):7.1f}")
    print(f"  one wide block-diag mm {_us(lambda: wide_h @ wide_w):7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="members K")
    ap.add_argument("--epochs", type=int, default=2, help="epochs to average over")
    args = ap.parse_args()
    torch.set_num_threads(1)
    before = machine()
    ds = generate(GenConfig(p=0.2, seed=1, episodes=3000))
    spec = TaskSpec.of_dataset(ds.meta)
    mc = ModelConfig.build(spec, Architecture(core="lstm", layers=3, units=50))
    mc = replace(mc, n_input=spec.n_input, heads=spec.heads)
    cfgs = [TrainConfig(batch_size=4, seed=s) for s in range(1, args.seeds + 1)]
    train_b, val_b = to_batch(ds, "train"), to_batch(ds, "val")
    clock = dict.fromkeys(PHASES, 0.0)
    with tempfile.TemporaryDirectory() as d:
        members = [_Member.start(ds, Path(d) / f"m{c.seed}", mc, c, False, spec) for c in cfgs]
        stack = _Stack(mc, members)
        for e in range(args.epochs):
            _epoch(stack, train_b, e, cfgs[0].batch_size, clock)
            t0 = time.process_time()
            stack.metrics(train_b)
            stack.metrics(val_b)
            clock["metrics"] += time.process_time() - t0
    total = sum(clock.values())
    for name in PHASES:
        v = clock[name] / args.epochs
        print(f"{name:15s} {v:6.3f} s  {100 * clock[name] / total:5.1f} %")
    print(f"{'epoch':15s} {total / args.epochs:6.3f} s CPU, K={args.seeds}")
    _products(args.seeds)
    print(f"machine: {describe(before)} before, load {' '.join(map(str, machine()['load']))} after")


if __name__ == "__main__":
    main()
