"""``neuroplanner generate``: an expert dataset (thesis §4.2.1), every option a GenConfig field."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from neuroplanner.cli.flags import add_flags, build
from neuroplanner.data.dataset import GenConfig

HELP = "generate an expert dataset (thesis §4.2.1)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="dataset directory to write")
    add_flags(p, GenConfig)
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(a: argparse.Namespace) -> int:
    from neuroplanner.data.dataset import generate_to
    from neuroplanner.data.summary import format_summary, summarize_dataset

    cfg = build(GenConfig, a)
    ds = generate_to(cfg, a.out, overwrite=a.overwrite, progress=sys.stderr.isatty())
    s = summarize_dataset(ds)
    print(json.dumps(s, indent=2) if a.json else f"wrote {a.out}\n{format_summary(s)}")
    return 0
