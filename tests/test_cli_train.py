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
    argv += ("--crowded", "3", "--crowded-cubes", "4")
    rc, text, _ = _run(capsys, "train", "--out", out, *argv, "--cubes", "1,2", "--seed", "3")
    assert rc == 0 and f"wrote {out}" in text
    train = json.loads((out / "config.json").read_text())["train"]
    assert train["seed"] == 3 and train["cubes"] == [1, 2] and train["lr"] == 0.003
    assert train["crowded"] == 3 and train["crowded_cubes"] == [4]
    # the model's own world is the two-arm table: rollout runs it and the expert on one seed set
    rc, text, _ = _run(capsys, "rollout", out, "--episodes", "3", "--cubes", "2", "--json")
    rows = json.loads(text)["rows"]
    assert rc == 0 and [r["planner"] for r in rows] == ["learned", "expert"]
    assert rows[1]["success"] == 100.0 and rows[0]["episodes"] == 3


def test_the_two_arm_world_runs_the_expert_and_refuses_the_swaps_flags(
    capsys: pytest.CaptureFixture,
) -> None:
    rc, text, _ = _run(capsys, "rollout", "expert", "--world", "two-arms", "--episodes", "4")
    assert rc == 0 and text.startswith("| planner | condition |") and "TwoArms-v0" in text
    rc, _, err = _run(capsys, "rollout", "expert", "--world", "two-arms", "--no-shield")
    assert rc == 2 and "--no-shield does not apply to the two-arms world" in err
    rc, _, err = _run(capsys, "rollout", "swap-memory", "--world", "two-arms")
    assert rc == 2 and "no two-arm model" in err
