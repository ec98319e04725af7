"""``neuroplanner plan``: one task in, one validated plan file out."""

from __future__ import annotations

from pathlib import Path

import pytest

from neuroplanner.cli import main
from neuroplanner.world.stacking import ipc2023


@pytest.fixture
def task_files(tmp_path: Path) -> tuple[Path, Path]:
    dom, prob = tmp_path / "domain.pddl", tmp_path / "p.pddl"
    dom.write_text(ipc2023.DOMAIN_TEXT)
    prob.write_text(ipc2023.problem_text(7, 3, 1009, "t"))
    return dom, prob


def test_plan_writes_a_valid_plan_and_refuses_to_overwrite(
    task_files: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dom, prob = task_files
    out = tmp_path / "p.plan"
    assert main(["plan", str(dom), str(prob), "--out", str(out), "--policy", "expert"]) == 0
    assert "valid (unified-planning)" in capsys.readouterr().out
    assert out.read_text().rstrip().endswith("(unit cost)")
    assert main(["plan", str(dom), str(prob), "--out", str(out), "--policy", "expert"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    args = ["plan", str(dom), str(prob), "--out", str(out), "--policy", "us-greedy"]
    assert main([*args, "--overwrite"]) == 0


def test_unknown_policy_is_one_line(task_files: tuple[Path, Path], tmp_path: Path) -> None:
    dom, prob = task_files
    out = tmp_path / "x.plan"
    assert main(["plan", str(dom), str(prob), "--out", str(out), "--policy", "no/such"]) == 2
    assert not out.exists()
