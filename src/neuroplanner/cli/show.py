"""``neuroplanner show``: a dataset's summary, an episode, the length histogram."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "summarise a dataset and render an episode"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", type=Path, help="dataset directory")
    p.add_argument("--episode", type=int, default=None, help="render episode K")
    p.add_argument("--plot", type=Path, default=None, help="write the length histogram PNG here")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(a: argparse.Namespace) -> int:
    from neuroplanner.data.summary import show

    text, written = show(a.data, episode=a.episode, plot=a.plot, as_json=a.json)
    print(text)
    for path in written:
        print(f"wrote {path}", file=sys.stderr)
    return 0
