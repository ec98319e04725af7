"""``neuroplanner plan DOMAIN PROBLEM --out PLAN``: solve one Blocksworld task, write the IPC
plan file, validated by an independent validator (unified-planning)."""

from __future__ import annotations

import argparse
from pathlib import Path

from neuroplanner.errors import NeuroplannerError

HELP = "solve one PDDL Blocksworld task and write a validated IPC plan file"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("domain", type=Path, help="PDDL domain file (the 4-operator Blocksworld)")
    p.add_argument("problem", type=Path, help="PDDL problem file")
    p.add_argument("--out", type=Path, required=True, help="plan file to write")
    p.add_argument(
        "--policy",
        default=None,
        help="expert, gn1, us-greedy, or a learned model (directory or shipped name); "
        "default: the shipped blocksworld model, else the expert (said on stderr)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing plan file")


def run(a: argparse.Namespace) -> int:
    from neuroplanner.baselines.stacking import solve
    from neuroplanner.io import check_out_file, write_text

    out = check_out_file(a.out, "--out")
    if out.exists() and not a.overwrite:
        raise NeuroplannerError(f"--out {out} exists: give --overwrite to replace it")
    res = solve(a.domain, a.problem, a.policy)
    if not res.valid:
        raise NeuroplannerError(f"the {res.policy} plan is invalid ({res.reason}); nothing written")
    write_text(out, res.text)
    print(
        f"{out}: {res.cost} actions by {res.policy} in {res.seconds:.2f} s, valid "
        f"(unified-planning), lower bound {res.lower_bound}"
    )
    return 0
