"""``neuroplanner train`` for every task: one flag syntax across tasks, each task its own
defaults, and a flag the task has no field for refused in one line (exit 2)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from neuroplanner.cli import main


def _run(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (("--task", "blocksworld", "--view", "npi"), "--view"),
        (("--task", "two-arms", "--layers", "2"), "--layers"),
        (("--task", "two-arms", "--no-ties"), "--no-ties"),
        (("--task", "blocksworld", "--data", "d"), "--data"),
        (("--task", "rearrange", "--epochs", "3"), "--epochs"),
        (
            (
                "--min-blocks",
                "3",
            ),
            "--min-blocks",
        ),
    ],
)
def test_a_flag_of_another_task_is_refused_in_one_line(
    capsys: pytest.CaptureFixture, tmp_path: Path, argv: tuple[str, ...], flag: str
) -> None:
    rc, _, err = _run(capsys, "train", "--out", tmp_path / "m", *argv)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"{flag} does not apply to --task" in err and "its flags:" in err
    assert not (tmp_path / "m").exists()


def test_two_arms_trains_through_the_verb_with_the_shared_flags(
    capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    out = tmp_path / "m"
    argv = ("--task", "two-arms", "--episodes", "2", "--dagger-rounds", "0", "--epochs", "1")
    rc, text, _ = _run(capsys, "train", "--out", out, *argv, "--cubes", "1,2", "--seed", "3")
    assert rc == 0 and f"wrote {out}" in text
    train = json.loads((out / "config.json").read_text())["train"]
    assert train["seed"] == 3 and train["cubes"] == [1, 2] and train["lr"] == 0.003
