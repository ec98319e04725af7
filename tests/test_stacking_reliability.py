"""The stacking world's training under a second writer and under SIGKILL (issue 22): one
winner whose weights and config agree, the loser one line; a kill leaves no model or a whole
one, and the next run goes through."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from races import race

SRC = str(Path(__file__).resolve().parents[1] / "src")
TRAIN = [sys.executable, "-m", "neuroplanner", "train", "--task", "blocksworld"]
TINY = ["--min-blocks", "2", "--max-blocks", "3", "--expert-episodes", "2"]
TINY += ["--random-states", "10", "--dagger-rounds", "0", "--steps", "2"]
ENV = {**os.environ, "PYTHONPATH": SRC, "OMP_NUM_THREADS": "1"}


def test_two_stacking_trains_into_one_out_never_mix_or_both_succeed(tmp_path: Path) -> None:
    from neuroplanner.training.stacking import load

    (tmp_path / "alias").symlink_to("x")  # dangling until a winner makes x
    cmds = [
        [*TRAIN, "--out", str(tmp_path / name), *TINY, "--seed", str(s)]
        for name, s in (("x", 1), ("alias", 2))
    ]
    winner = race(cmds, ENV)
    _, meta = load(tmp_path / "x")
    assert meta["train"]["seed"] == winner
    assert sorted(os.listdir(tmp_path)) == ["alias", "x"]
    assert sorted(os.listdir(tmp_path / "x")) == ["config.json", "weights.safetensors"]


def test_a_killed_stacking_train_leaves_no_model_and_the_next_run_goes_through(
    tmp_path: Path,
) -> None:
    from neuroplanner.training.stacking import load

    out = tmp_path / "m"
    proc = subprocess.Popen([*TRAIN, "--out", str(out), *TINY], env=ENV, stderr=subprocess.PIPE)
    time.sleep(1.5)  # importing torch and drawing data: the run is under way, not saved
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists() or sorted(os.listdir(out)) == ["config.json", "weights.safetensors"]
    rerun = subprocess.run([*TRAIN, "--out", str(out), *TINY], env=ENV, capture_output=True)
    if rerun.returncode == 0:
        load(out)
    else:  # the killed run had finished after all: the model is whole and kept
        assert b"never overwritten" in rerun.stderr
        load(out)
    assert [n for n in os.listdir(tmp_path) if n != "m"] == []  # no temp dir, no lock left
