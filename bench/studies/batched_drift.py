"""How long a batched member stays equal to its run alone, epoch by epoch (§4.2.5 setup), and
whether the drift after that is the training's own sensitivity to rounding.

Trains one seed of ``discrete-p0.2-3x50`` three ways for ``--epochs`` epochs:

- **alone** with ``train()``;
- **batched**, as member 1 of ``--seeds`` members with ``train_batched()``;
- **nudged** (the control): alone again, but after epoch 1 every weight is moved by one ulp
  (``torch.nextafter``, a relative change of ~1e-7, what one rounding in another summation order
  does) and the run resumed with ``train --resume`` semantics.

It prints, per epoch, the validation accuracies and how far batched and nudged are from alone
(largest |weight difference| and |validation action-loss difference|). If the nudged run
leaves alone at the same epoch and by as much as the batched one, the drift is not an error of
batched training but the run's own amplification of rounding: any change of kernel, BLAS or
CPU does the same. ``--experiment NAME`` takes another registry experiment's data, network and
training settings instead (e.g. ``echo-variable``).
Run: python bench/studies/batched_drift.py [--epochs 12] [--seeds 5]
     [--experiment discrete-p0.2-3x50]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

from neuroplanner.data.dataset import generate
from neuroplanner.data.spec import TaskSpec
from neuroplanner.experiments.registry import DEFAULT_TRAIN, EXPERIMENTS
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.timing import describe, machine
from neuroplanner.training.batched import train_batched
from neuroplanner.training.checkpoint import load_tensors, read_meta, save_checkpoint
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.train import LAST, train


def _nudge(run: Path) -> None:
    """Move every weight in ``run``'s last checkpoint by one ulp, towards +inf."""
    tensors = load_tensors(run / LAST)
    nudged = {
        k: torch.nextafter(v, torch.full_like(v, float("inf"))) if k.startswith("model.") else v
        for k, v in tensors.items()
    }
    save_checkpoint(run / LAST, nudged, read_meta(run / LAST))


def _weight_gap(a: Path, b: Path) -> float:
    ta, tb = load_tensors(a), load_tensors(b)
    return max(float((ta[k] - tb[k]).abs().max()) for k in ta if k.startswith("model."))


def _history(run: Path) -> list[dict]:
    return json.loads((run / "metrics.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--seeds", type=int, default=5, help="batch size K; seed 1 is compared")
    ap.add_argument("--experiment", default="discrete-p0.2-3x50", choices=list(EXPERIMENTS))
    args = ap.parse_args()
    torch.set_num_threads(1)
    before = machine()
    ex = EXPERIMENTS[args.experiment]
    ds = generate(ex.gen)
    mc = ModelConfig.build(TaskSpec.of_dataset(ds.meta), Architecture(**ex.model))
    # no early stopping: a plateau must not end one of the compared runs before the others
    base = {**DEFAULT_TRAIN, **ex.train, "epochs": args.epochs, "patience": 10**6}
    cfgs = [TrainConfig(**{**base, "seed": s}) for s in range(1, args.seeds + 1)]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        alone, nudged = work / "alone", work / "nudged"
        # epoch by epoch, so that every epoch's weights can be compared
        members = [work / f"member{c.seed}" for c in cfgs]
        train(ds, nudged, mc, cfgs[0], stop_after=1)
        _nudge(nudged)
        for e in range(1, args.epochs + 1):
            train(ds, alone, mc, cfgs[0], resume=e > 1, stop_after=1)
            train_batched(ds, members, mc, cfgs, resume=e > 1, stop_after=1)
            if e > 1:
                train(ds, nudged, mc, cfgs[0], resume=True, stop_after=1)
            a = _history(alone)[-1]
            b, n = _history(members[0])[-1], _history(nudged)[-1]
            acc = next(k for k in a if k.startswith("val/") and k.endswith("_acc"))
            loss = acc.replace("_acc", "_loss")
            rows.append(
                {
                    "epoch": e,
                    "val_acc_alone": a[acc],
                    "val_acc_batched": b[acc],
                    "val_acc_nudged": n[acc],
                    "weights_batched": _weight_gap(alone / LAST, members[0] / LAST),
                    "weights_nudged": _weight_gap(alone / LAST, nudged / LAST),
                    "loss_batched": abs(a[loss] - b[loss]),
                    "loss_nudged": abs(a[loss] - n[loss]),
                }
            )
            r = rows[-1]
            print(
                f"epoch {e:3d}  {acc} alone {r['val_acc_alone']:.6f} batched "
                f"{r['val_acc_batched']:.6f} nudged {r['val_acc_nudged']:.6f}  |weights - alone| "
                f"batched {r['weights_batched']:.2e} nudged {r['weights_nudged']:.2e}  "
                f"|val loss - alone| batched {r['loss_batched']:.2e} "
                f"nudged {r['loss_nudged']:.2e}",
                flush=True,
            )
    print(json.dumps({"machine": describe(before), "rows": rows}))


if __name__ == "__main__":
    main()
