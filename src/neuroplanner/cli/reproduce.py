"""``neuroplanner reproduce``: re-run the thesis's experiments (or the designs beyond it) and
tabulate them beside the thesis's figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "re-run the thesis's experiments and tabulate"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroplanner.experiments.registry import EXPERIMENTS, GROUPS

    p.add_argument(
        "names", nargs="*", help=f"experiments (default: the --group): {', '.join(EXPERIMENTS)}"
    )
    p.add_argument(
        "--group",
        default=None,
        choices=list(GROUPS),
        help="thesis (default: every thesis experiment) or beyond (the designs "
        "compared for closed-loop success)",
    )
    p.add_argument("--out", type=Path, required=True, help="directory for data, runs, tables")
    p.add_argument("--jobs", type=int, default=2, help="runs in parallel (default 2)")


def run(a: argparse.Namespace) -> int:
    from neuroplanner.errors import NeuroplannerError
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
