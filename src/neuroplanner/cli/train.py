"""``neuroplanner train``: a planner network on a dataset. The defaults are the thesis's §4.2.5
setup (a 3x50 LSTM, batch 4, Adam 1e-3, early stopping with patience 25)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from neuroplanner.cli.flags import add_flags, build
from neuroplanner.data.spec import VIEWS
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.config import Architecture
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.rearrange_config import RearrangeConfig

HELP = "train a planner network on a dataset"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--task",
        default="swap",
        choices=("swap", "rearrange"),
        help="swap: a network on --data (the thesis); rearrange: an N-cube rearrangement "
        "planner on expert and DAgger decisions drawn from --seed, or read from --data (a "
        "`generate --task rearrange` dataset) (default: swap)",
    )
    p.add_argument("--data", type=Path, default=None, help="dataset directory")
    p.add_argument("--out", type=Path, required=True, help="run directory to write")
    add_flags(p.add_argument_group("network"), Architecture)
    add_flags(p.add_argument_group("training"), TrainConfig)
    p.add_argument(
        "--view",
        default="flat",
        choices=VIEWS,
        help="how a swap dataset is read: flat (one sequence per episode, the thesis) or npi "
        "(the hierarchical programs' execution traces, thesis §5.0.2) (default: flat)",
    )
    p.add_argument("--resume", action="store_true", help="continue a killed run in --out")
    add_flags(  # --seed is shared; --lr is the swap network's
        p.add_argument_group("rearrangement (--task rearrange)"),
        RearrangeConfig,
        exclude=("seed", "lr"),
    )


def run(a: argparse.Namespace) -> int:
    if a.task == "rearrange":
        return _rearrange(a)
    if a.data is None:
        raise NeuroplannerError("--data is required: a dataset directory from `generate`")
    from neuroplanner.training.train import train_run

    summary = train_run(
        a.data,
        a.out,
        build(Architecture, a),
        build(TrainConfig, a),
        view=a.view,
        resume=a.resume,
        progress=sys.stderr.isatty(),
    )
    shown = {k: round(v, 4) for k, v in summary["best"].items() if k.startswith("val/")}
    print(f"best epoch {summary['best_epoch']} of {summary['epochs']}: {shown}")
    print(f"wrote {a.out}/best.safetensors, metrics.csv and curves_*.png")
    return 0


def _rearrange(a: argparse.Namespace) -> int:
    from neuroplanner.training.rearrange import train_to

    if a.resume:
        raise NeuroplannerError("--task rearrange trains in one go: drop --resume")
    cfg = build(RearrangeConfig, a, exclude=("seed", "lr"))
    cfg = dataclasses.replace(cfg, seed=a.seed)
    log = (lambda m: print(m, file=sys.stderr)) if sys.stderr.isatty() else (lambda m: None)
    record = train_to(a.out, cfg, log, data=a.data)
    print(
        f"wrote {a.out}/weights.safetensors and config.json ({cfg.design}, seed {cfg.seed}, "
        f"{record['phases'][-1]['decisions']} decisions, {record['cpu_seconds']} s CPU)"
    )
    return 0
