"""``neuroplanner rollout``: closed-loop task success under failures, every option a
:class:`~neuroplanner.evaluation.closed_loop.RolloutConfig` field."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from neuroplanner.cli.flags import add_flags, build
from neuroplanner.evaluation.closed_loop import RolloutConfig

HELP = "closed-loop task success under failures"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", help="run directory, models/NAME or checkpoint; or 'expert'")
    add_flags(p, RolloutConfig)
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        help="with --sweep: PNG of success vs p; with --sweep-cubes: success and latency vs N",
    )
    p.add_argument("--gif", type=Path, default=None, help="write episode 0 as an animated GIF")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--continuous",
        action="store_true",
        help="rearrangement in the continuous domain [0,1]^2 (models/rearrange-continuous, "
        "chosen by itself for that model; --grid G sets the cell width 1/G)",
    )


def run(a: argparse.Namespace) -> int:
    from neuroplanner.evaluation.closed_loop import rollout_report
    from neuroplanner.evaluation.rearrange_continuous import closed_loop, is_continuous_model

    if a.continuous or is_continuous_model(a.run):
        report = closed_loop(a.run, build(RolloutConfig, a), gif=a.gif, plot=a.plot)
    else:
        report = rollout_report(
            a.run, build(RolloutConfig, a), gif=a.gif, plot=a.plot, progress=sys.stderr.isatty()
        )
    print(report.to_json() if a.json else report.text(), flush=True)
    for line in report.written:  # after the table, so that a terminal shows them in this order
        print(line, file=sys.stderr)
    return 0
