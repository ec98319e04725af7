"""How long a batched member stays equal to its run alone, epoch by epoch (§4.2.5 setup).

Trains one seed of ``discrete-p0.2-3x50`` alone with ``train()`` and as a member of a batch of
``--seeds`` with ``train_batched()``, for ``--epochs`` epochs, and prints per epoch both
validation accuracies and how far the losses are apart. Float-level differences (other kernels
sum in another order) stay at ~1e-8 for a few thousand steps, then grow: a long run is chaotic
in its rounding. Run: python bench/batched_drift.py [--epochs 12] [--seeds 5]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

from neuroplanner.data.dataset import GenConfig, generate
from neuroplanner.data.spec import TaskSpec
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.training.batched import train_batched
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.train import train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--seeds", type=int, default=5, help="batch size K; seed 1 is compared")
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds = generate(GenConfig(p=0.2, seed=1, episodes=3000))
    mc = ModelConfig.build(TaskSpec.of_dataset(ds.meta), Architecture(layers=3, units=50))
    cfgs = [
        TrainConfig(epochs=args.epochs, patience=25, batch_size=4, seed=s)
        for s in range(1, args.seeds + 1)
    ]
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        train(ds, work / "alone", mc, cfgs[0])
        train_batched(ds, [work / f"member{c.seed}" for c in cfgs], mc, cfgs)
        a = json.loads((work / "alone" / "metrics.json").read_text())
        b = json.loads((work / "member1" / "metrics.json").read_text())
    for ra, rb in zip(a, b, strict=True):
        print(
            f"epoch {ra['epoch']:3d}  val/action_acc alone {ra['val/action_acc']:.6f} "
            f"batched {rb['val/action_acc']:.6f}  "
            f"|val/action_loss diff| {abs(ra['val/action_loss'] - rb['val/action_loss']):.2e}  "
            f"|train/loss diff| {abs(ra['train/loss'] - rb['train/loss']):.2e}"
        )


if __name__ == "__main__":
    main()
