"""``reproduce two-arms``: the tables of docs/two-arms.md by name, with the shipped model."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("ortools")

from neuroplanner.experiments.registry import NAMED
from neuroplanner.experiments.twoarms import TwoArms


def test_the_defaults_are_the_published_runs() -> None:
    e = NAMED["two-arms"]
    assert isinstance(e, TwoArms) and e.run_model == "two-arms" and e.seed == 50_000
    assert (e.tasks, e.optimum_sizes, e.speedup_episodes) == (20, (2, 3, 4, 5, 6), 100)
    assert e.success_sizes == ((2, 10), (8, 10), (16, 10)) and e.big_size == (64, 16)


def test_a_tiny_run_writes_every_table(tmp_path: Path) -> None:
    e = TwoArms(
        tasks=1,
        optimum_sizes=(2,),
        limit=5.0,
        speedup_episodes=1,
        success_episodes=1,
        success_sizes=((2, 10),),
        big_episodes=1,
        big_size=(3, 10),
        big_p=(0.2,),
        big_q=(0.05,),
        big_splits=(0.6,),
        replan_episodes=1,
        replan_sizes=(2,),
    )
    text = e.run(tmp_path, log=lambda m: None)
    rec = json.loads((tmp_path / "results-two-arms.json").read_text())
    parts = [r["part"] for r in rec["rows"]]
    assert parts.count("optimum") == 1 and parts.count("speedup") == 1
    (opt,) = [r for r in rec["rows"] if r["part"] == "optimum"]
    assert opt["learned_over_optimum"]["unsolved"] == 0  # the shipped policy, by its name
    (sp,) = [r for r in rec["rows"] if r["part"] == "speedup"]
    assert sp["over_one_arm_at_a_time"]["one-arm-at-a-time"] == 1.0
    assert all(r["arm_conflicts"] == 0 and r["livelocks"] == 0 for r in sp["rows"])
    assert "| arm conflicts | inapplicable | livelocks |" in text
    assert "| N | tasks | unproved |" in text and "The CP-SAT replanner" in text
