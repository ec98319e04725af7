"""K seeds of the §4.2.5 setup trained as one batched model against K runs one after another.

The setup of ``discrete-p0.2-3x50`` (3000 episodes, p 0.2, 3x50 LSTM, batch 4), a fixed number
of epochs each, one torch thread for both. Each run trains the K members batched (the LSTM's
recurrence in C, ``training/native.py``), then batched again on the torch path that is used
where no C compiler is found, then the same K members alone with ``train()``, and checks that
they agree; the throughput ratio is the sequential time over the batched time of that run.
Wall time and this process's CPU time are both reported: CPU time is what other jobs on a
shared machine disturb least.

Run: python bench/bench_batched.py [--seeds 5] [--epochs 1] [--runs 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from neuroplanner.data.dataset import GenConfig, generate
from neuroplanner.data.spec import TaskSpec
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.timing import Timing, claim, describe, machine
from neuroplanner.training import native
from neuroplanner.training.batched import train_batched
from neuroplanner.training.checkpoint import load_tensors
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.train import train

TARGET = 3.0


def _clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _diff(work: Path, arm: str, cfgs: list[TrainConfig]) -> float:
    """The largest weight difference between an arm's members and their runs alone."""
    return max(
        float((a[k] - b[k]).abs().max())
        for c in cfgs
        for a, b in [
            (
                load_tensors(work / f"{arm}-{c.seed}" / "last.safetensors"),
                load_tensors(work / f"alone-{c.seed}" / "last.safetensors"),
            )
        ]
        for k in a
        if k.startswith("model.")
    )


def _torch_path(ds, mc: ModelConfig, cfgs: list[TrainConfig], work: Path) -> None:
    """``train_batched`` as it runs where no C compiler is found."""
    real = native.available
    native.available = lambda: False  # type: ignore[assignment]
    try:
        train_batched(ds, [work / f"torch-{c.seed}" for c in cfgs], mc, cfgs)
    finally:
        native.available = real  # type: ignore[assignment]


def _one_run(ds, mc: ModelConfig, cfgs: list[TrainConfig], work: Path) -> dict:
    w0, c0 = _clocks()
    train_batched(ds, [work / f"batched-{c.seed}" for c in cfgs], mc, cfgs)
    w1, c1 = _clocks()
    _torch_path(ds, mc, cfgs, work)
    wt, ct = _clocks()
    for c in cfgs:
        train(ds, work / f"alone-{c.seed}", mc, c)
    w2, c2 = _clocks()
    return {
        "batched_s": w1 - w0,
        "batched_torch_s": wt - w1,
        "sequential_s": w2 - wt,
        "batched_cpu_s": c1 - c0,
        "batched_torch_cpu_s": ct - c1,
        "sequential_cpu_s": c2 - ct,
        "max_weight_diff": _diff(work, "batched", cfgs),
        "max_weight_diff_torch_path": _diff(work, "torch", cfgs),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="members K (seeds 1..K)")
    ap.add_argument("--epochs", type=int, default=1, help="epochs per member and run")
    ap.add_argument("--runs", type=int, default=5, help="repetitions (at least 5 for a claim)")
    ap.add_argument("--episodes", type=int, default=3000, help="dataset size (§4.2.5: 3000)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))])  # the first optimizer imports for ~3 s
    before = machine()
    ds = generate(GenConfig(p=0.2, seed=1, episodes=args.episodes))
    arch = Architecture(core="lstm", layers=3, units=50)
    mc = ModelConfig.build(TaskSpec.of_dataset(ds.meta), arch)
    cfgs = [
        TrainConfig(batch_size=4, epochs=args.epochs, patience=25, seed=s)
        for s in range(1, args.seeds + 1)
    ]
    runs = []
    for r in range(args.runs):
        with tempfile.TemporaryDirectory() as d:
            runs.append(_one_run(ds, mc, cfgs, Path(d)))
        print(f"run {r + 1}: " + ", ".join(f"{k} {v:.4g}" for k, v in runs[-1].items()), flush=True)
    after = machine()
    wall = Timing(tuple(x["sequential_s"] / x["batched_s"] for x in runs), "x", True)
    cpu = Timing(tuple(x["sequential_cpu_s"] / x["batched_cpu_s"] for x in runs), "x", True)
    torch_wall = Timing(tuple(x["sequential_s"] / x["batched_torch_s"] for x in runs), "x", True)
    per_epoch = Timing(tuple(x["batched_s"] / args.epochs for x in runs), "s")
    res = {
        "setup": f"K={args.seeds} seeds, {args.episodes} episodes, 3x50 LSTM, batch 4, "
        f"{args.epochs} epoch(s) per run, 1 torch thread",
        "machine_before": before,
        "machine_after": after,
        "throughput_ratio_wall": wall.to_dict(),
        "throughput_ratio_cpu": cpu.to_dict(),
        "throughput_ratio_wall_torch_path": torch_wall.to_dict(),
        "native": native.available(),
        "batched_epoch_s": per_epoch.to_dict(),
        "sequential_epoch_s": Timing(
            tuple(x["sequential_s"] / args.epochs for x in runs), "s"
        ).to_dict(),
        "max_weight_diff": max(x["max_weight_diff"] for x in runs),
    }
    print(json.dumps(res, indent=2))
    if args.json:
        args.json.write_text(json.dumps({**res, "runs": runs}, indent=2) + "\n")
    print(f"machine: {describe(before)} before, load {' '.join(map(str, after['load']))} after")
    print(f"batched epoch (all {args.seeds} members): {per_epoch}")
    print(claim(f"batched throughput (wall) over {args.seeds} sequential runs", wall, TARGET))
    print(claim(f"batched throughput (CPU time) over {args.seeds} sequential runs", cpu, TARGET))
    print(f"the torch path (no C compiler), batched over sequential: {torch_wall}")
    print(f"largest weight difference batched vs alone: {res['max_weight_diff']:.3g}")


if __name__ == "__main__":
    main()
