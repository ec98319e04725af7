"""``neuroplanner generate``: an expert dataset (thesis §4.2.1), every option a GenConfig field."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from neuroplanner.cli.flags import add_flags, build
from neuroplanner.data.dataset import GenConfig
from neuroplanner.errors import NeuroplannerError
from neuroplanner.training.rearrange_config import DecisionDataConfig

HELP = "generate an expert dataset (thesis §4.2.1)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="dataset directory to write")
    add_flags(p, GenConfig)
    for act in p._actions:  # one more task; it is not a GenConfig one (see _rearrange)
        if act.dest == "task" and act.choices is not None:
            act.choices = (*act.choices, "rearrange")
            act.help = (act.help or "").replace(
                " (default",
                ", or rearrange (the decision dataset of train --task rearrange) (default",
            )
    add_flags(p.add_argument_group("rearrangement (--task rearrange)"), DecisionDataConfig)
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(a: argparse.Namespace) -> int:
    if a.task == "rearrange":
        return _rearrange(a)
    from neuroplanner.data.dataset import generate_to
    from neuroplanner.data.summary import format_summary, summarize_dataset

    cfg = build(GenConfig, a)
    ds = generate_to(cfg, a.out, overwrite=a.overwrite, progress=sys.stderr.isatty())
    s = summarize_dataset(ds)
    print(json.dumps(s, indent=2) if a.json else f"wrote {a.out}\n{format_summary(s)}")
    return 0


def _rearrange(a: argparse.Namespace) -> int:
    """Random legal states and expert-episode states with their optimal-action labels, on
    --grid with failures p ~ U[0, --p], drawn from --seed."""
    from neuroplanner.training.rearrange import generate_to

    if a.overwrite:
        raise NeuroplannerError("--task rearrange never overwrites: give a new --out")
    cfg = build(DecisionDataConfig, a).train_config(a.grid, a.p, a.seed)
    n = generate_to(a.out, cfg)
    print(f"wrote {a.out}: {n} decisions, cubes {','.join(map(str, cfg.cubes))}, grid {a.grid}")
    return 0
