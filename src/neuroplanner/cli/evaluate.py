"""``neuroplanner evaluate``: per-step accuracy on the test split and on the long set."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HELP = "per-step accuracy on the test split and the long set"


def add_arguments(p: argparse.ArgumentParser) -> None:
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


def run(a: argparse.Namespace) -> int:
    from neuroplanner.evaluation.metrics import evaluate_run

    res = evaluate_run(a.run, data=a.data, long_set=not a.no_long, progress=sys.stderr.isatty())
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    for name, r in res.items():
        print(f"[{name}] " + "  ".join(f"{k} {v}" for k, v in r.items()))
    return 0
