"""Batched members against their runs alone at a given batch size: the largest weight difference.

K seeds of the §4.2.5 setup (3x50 LSTM, 3000 episodes, p 0.2) trained as one batched model for
a few epochs, then each alone with ``train()``; prints each seed's largest weight difference.
``--torch-path`` runs the batched model on the torch recurrence (as where no C compiler is found).
Run: python bench/studies/batched_vs_alone.py [--batch 16] [--epochs 2] [--seeds 11,12,13,14,15]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch

from neuroplanner.data.dataset import GenConfig, generate
from neuroplanner.data.spec import TaskSpec
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.training import native
from neuroplanner.training.batched import train_batched
from neuroplanner.training.checkpoint import load_tensors
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.train import train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16, help="batch size of every member")
    ap.add_argument("--epochs", type=int, default=2, help="epochs of every member")
    ap.add_argument("--seeds", default="11,12,13,14,15", help="comma-separated training seeds")
    ap.add_argument("--torch-path", action="store_true", help="batched on the torch recurrence")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.torch_path:
        native.available = lambda: False  # type: ignore[assignment]
    ds = generate(GenConfig(p=0.2, seed=1, episodes=3000))
    arch = Architecture(core="lstm", layers=3, units=50)
    mc = ModelConfig.build(TaskSpec.of_dataset(ds.meta), arch)
    cfgs = [
        TrainConfig(batch_size=args.batch, epochs=args.epochs, patience=100, seed=int(s))
        for s in args.seeds.split(",")
    ]
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        train_batched(ds, [work / f"b{c.seed}" for c in cfgs], mc, cfgs)
        for c in cfgs:
            train(ds, work / f"a{c.seed}", mc, c)
            a = load_tensors(work / f"a{c.seed}" / "last.safetensors")
            b = load_tensors(work / f"b{c.seed}" / "last.safetensors")
            diff = max(float((a[k] - b[k]).abs().max()) for k in a if k.startswith("model."))
            print(f"seed {c.seed}: largest weight difference batched vs alone {diff:.3g}")
    print("recurrence:", "torch" if args.torch_path or not native.available() else "C")


if __name__ == "__main__":
    main()
