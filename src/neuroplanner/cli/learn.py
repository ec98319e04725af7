"""CLI verbs that learn and measure: ``train``, ``evaluate``, ``reproduce``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from neuroplanner.cli import command
from neuroplanner.errors import NeuroplannerError


def _weights(s: str) -> tuple[tuple[str, float], ...]:
    try:
        return tuple((k, float(v)) for k, v in (kv.split("=") for kv in s.split(",")))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"weights {s!r} must look like action=1,arg_x=0.5"
        ) from None


def _add_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", type=Path, required=True, help="dataset directory")
    p.add_argument("--out", type=Path, required=True, help="run directory to write")
    p.add_argument("--core", default="lstm", help="lstm (default), gru, or mlp (with --memory)")
    p.add_argument("--layers", type=int, default=3, help="stacked layers (default 3)")
    p.add_argument("--units", type=int, default=50, help="units per layer (default 50)")
    p.add_argument(
        "--memory",
        action="store_true",
        help="feed the first observation back at every step (external task memory)",
    )
    p.add_argument(
        "--pointer",
        action="store_true",
        help="argument heads point at a cell the network has seen (discrete swap)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="with --pointer: feed the core the pairwise dot products of those cells",
    )
    p.add_argument("--batch-size", type=int, default=4, help="batch size (thesis: 4)")
    p.add_argument("--epochs", type=int, default=100, help="maximum epochs (default 100)")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    p.add_argument(
        "--patience",
        type=int,
        default=10,
        help="stop after this many epochs without a better validation accuracy",
    )
    p.add_argument(
        "--weights",
        type=_weights,
        default=(),
        help="loss weight per head, e.g. action=1,arg_x=0.5 (default 1 each)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of weights and batch order")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument(
        "--schedule",
        default="constant",
        help="learning-rate schedule: constant (thesis, default) or cosine",
    )
    p.add_argument(
        "--monitor",
        default="action",
        help="early stopping watches the validation "
        "action accuracy (action, default) or the mean of all class heads (all)",
    )
    p.add_argument("--resume", action="store_true", help="continue a killed run in --out")


@command("train", "train a planner network on a dataset")(_add_train)
def _train(a: argparse.Namespace) -> int:
    from neuroplanner.data.dataset import load
    from neuroplanner.networks.model import ModelConfig
    from neuroplanner.plots import training_curves
    from neuroplanner.training.tensors import pointer_slots, task_spec
    from neuroplanner.training.train import TrainConfig, train

    if not a.data.exists():
        raise NeuroplannerError(f"no dataset at {a.data}: run `neuroplanner generate` first")
    if a.core == "mlp" and not a.memory:
        raise NeuroplannerError("--core mlp has no memory of the task: add --memory")
    ds = load(a.data)
    spec = task_spec(ds.meta)
    slots = pointer_slots(ds.meta, a.memory) if a.pointer else ()
    if a.compare and not a.pointer:
        raise NeuroplannerError("--compare needs --pointer")
    mc = ModelConfig(
        spec["n_input"], spec["heads"], a.core, a.layers, a.units, a.memory, slots, a.compare
    )
    tc = TrainConfig(
        a.batch_size, a.epochs, a.lr, a.patience, a.seed, a.weights, a.threads, a.schedule
    )
    summary = train(ds, a.out, mc, tc, resume=a.resume, progress=sys.stderr.isatty())
    history = json.loads((a.out / "metrics.json").read_text())
    training_curves(history, a.out, title=str(a.out))
    best = summary["best"]
    shown = {k: round(v, 4) for k, v in best.items() if k.startswith("val/")}
    print(f"best epoch {summary['best_epoch']} of {summary['epochs']}: {shown}")
    print(f"wrote {a.out}/best.safetensors, metrics.csv and curves_*.png")
    return 0


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", type=Path, help="run directory or checkpoint file")
    p.add_argument(
        "--data",
        type=Path,
        default=None,
        help="dataset whose test split to score (default: the one trained on, "
        "if it is still where it was)",
    )
    p.add_argument("--no-long", action="store_true", help="skip the maxlen-100, p-0.45 set")
    p.add_argument("--json", action="store_true", help="print JSON")


@command("evaluate", "per-step accuracy on the test split and the long set")(_add_evaluate)
def _evaluate(a: argparse.Namespace) -> int:
    from neuroplanner.data.dataset import load
    from neuroplanner.evaluation.metrics import evaluate
    from neuroplanner.training.checkpoint import load_model

    if not a.run.exists():
        raise NeuroplannerError(f"no run at {a.run}")
    model, meta = load_model(a.run)
    ds = load(a.data) if a.data is not None else None
    res = evaluate(model, meta, ds, long_set=not a.no_long)
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    for name, r in res.items():
        print(f"[{name}] " + "  ".join(f"{k} {v}" for k, v in r.items()))
    return 0


def _add_reproduce(p: argparse.ArgumentParser) -> None:
    from neuroplanner.experiments.registry import EXPERIMENTS

    p.add_argument(
        "names", nargs="*", help=f"experiments (default: the --group): {', '.join(EXPERIMENTS)}"
    )
    p.add_argument(
        "--group",
        default=None,
        help="thesis (default: every thesis experiment) or beyond (the designs "
        "compared for closed-loop success)",
    )
    p.add_argument("--out", type=Path, required=True, help="directory for data, runs, tables")
    p.add_argument("--jobs", type=int, default=2, help="runs in parallel (default 2)")


@command("reproduce", "re-run the thesis's experiments and tabulate")(_add_reproduce)
def _reproduce(a: argparse.Namespace) -> int:
    from neuroplanner.experiments.registry import reproduce

    if a.jobs < 1:
        raise NeuroplannerError("--jobs must be at least 1")
    table = reproduce(
        a.names, a.out, jobs=a.jobs, group=a.group, log=lambda m: print(m, file=sys.stderr)
    )
    print(table)
    tag = a.group or ("custom" if a.names else "thesis")
    print(f"wrote {a.out}/results-{tag}.md and results-{tag}.json")
    return 0
