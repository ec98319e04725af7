"""``neuroplanner rollout``: closed-loop task success under failures, in any world; every
option a field of that world's config (:mod:`neuroplanner.evaluation.worlds`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from neuroplanner.cli.flags import add_union_flags, given
from neuroplanner.evaluation.worlds import CONFIGS, WORLD_NAMES

HELP = "closed-loop task success under failures"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", help="run directory, a shipped model's name or a checkpoint; or 'expert'")
    p.add_argument(
        "--world",
        choices=WORLD_NAMES,
        default=None,
        help="the world: grid (the swap), rearrange, rearrange-continuous, two-arms, or a "
        "simulated Panda world (a swap or, with a rearrangement model, a rearrangement; needs "
        "pybullet); "
        "default: the model's own",
    )
    add_union_flags(p, CONFIGS, exclude=("world",))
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
        help="the same as --world rearrange-continuous",
    )


def run(a: argparse.Namespace) -> int:
    from neuroplanner.errors import NeuroplannerError
    from neuroplanner.evaluation.worlds import rollout

    world = a.world
    if a.continuous:
        if world not in (None, "rearrange-continuous"):
            raise NeuroplannerError(f"--continuous is --world rearrange-continuous, not {world}")
        world = "rearrange-continuous"
    report = rollout(
        a.run,
        world,
        given(a, CONFIGS, exclude=("world",)),
        gif=a.gif,
        plot=a.plot,
        progress=sys.stderr.isatty(),
    )
    print(report.to_json() if a.json else report.text(), flush=True)
    for line in report.written:  # after the table, so that a terminal shows them in this order
        print(line, file=sys.stderr)
    return 0
