"""``neuroplanner reproduce``: re-run the thesis's experiments (or the designs beyond it) and
tabulate them beside the thesis's figures, or regenerate one of the other published tables
(``reproduce rearrange-table --out DIR``; ``reproduce --list`` names them all)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "re-run a published experiment (the thesis's, or another table) and tabulate"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroplanner.experiments.registry import EXPERIMENTS, GROUPS, NAMED

    p.add_argument(
        "names",
        nargs="*",
        help=f"experiments (default: the --group): {', '.join([*EXPERIMENTS, *NAMED])}",
    )
    p.add_argument("--list", action="store_true", help="name every experiment, one line each")
    p.add_argument(
        "--group",
        default=None,
        choices=list(GROUPS),
        help="thesis (default: every thesis experiment) or beyond (the designs "
        "compared for closed-loop success)",
    )
    p.add_argument("--out", type=Path, default=None, help="directory for data, runs, tables")
    p.add_argument(
        "--jobs", type=int, default=2, help="runs (or table conditions) in parallel (default 2)"
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="train every experiment with K seeds (its own seed s, s+1, ..., batched where the "
        "network allows) and report mean ± sd, min-max, closed loop pooled over seeds "
        "(default 1: one run, the table as before)",
    )
    p.add_argument(
        "--backend",
        default="local",
        choices=["local", "ray"],
        help="where runs go: local (default: --jobs processes here) or ray (Ray tasks on the "
        "cluster at --address, or a local Ray instance of --jobs CPUs)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join, e.g. auto or ray://head:10001 (with --backend ray); --out "
        "must be on a filesystem every node sees",
    )


def run(a: argparse.Namespace) -> int:
    from neuroplanner.errors import NeuroplannerError
    from neuroplanner.experiments.backends import Backend
    from neuroplanner.experiments.registry import NAMED, reproduce

    if a.list:
        print(listing())
        return 0
    if a.out is None:
        raise NeuroplannerError("reproduce needs --out DIR (or --list)")
    if a.jobs < 1:
        raise NeuroplannerError("--jobs must be at least 1")
    table = reproduce(
        a.names,
        a.out,
        jobs=a.jobs,
        group=a.group,
        log=lambda m: print(m, file=sys.stderr),
        seeds=a.seeds,
        backend=Backend(a.backend, workers=a.jobs, address=a.address),
    )
    print(table)
    for name in (n for n in a.names if n in NAMED):
        print(f"wrote {a.out}/results-{name}.md and results-{name}.json")
    if not a.names or any(n not in NAMED for n in a.names):
        tag = a.group or ("custom" if a.names else "thesis")
        tag += f"-seeds{a.seeds}" if a.seeds > 1 else ""
        print(f"wrote {a.out}/results-{tag}.md and results-{tag}.json")
    return 0


def listing() -> str:
    """Every experiment, one line each: its name, then its group and section or what it is."""
    from neuroplanner.experiments.registry import EXPERIMENTS, NAMED

    width = max(len(n) for n in [*EXPERIMENTS, *NAMED])
    lines = [f"{e.name:<{width}}  {e.group} §{e.section}" for e in EXPERIMENTS.values()]
    lines += [f"{e.name:<{width}}  {e.description}" for e in NAMED.values()]
    return "\n".join(lines)
