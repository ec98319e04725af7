"""``reproduce NAME`` for the figures a bench script makes: the scripts and flags exist, and a
run writes its commands' output and fails in one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from neuroplanner.errors import NeuroplannerError
from neuroplanner.experiments.bench_runs import RUNS, BenchRun
from neuroplanner.experiments.registry import NAMED

ROOT = Path(__file__).resolve().parents[1]


def test_every_run_is_named_and_its_scripts_take_its_flags() -> None:
    helps: dict[str, str] = {}
    for run in RUNS:
        assert NAMED[run.name] is run
        for cmd in run.commands:
            script = ROOT / cmd[0]
            assert script.is_file(), script
            if cmd[0] not in helps:
                done = subprocess.run(
                    [sys.executable, str(script), "--help"], capture_output=True, text=True
                )
                assert done.returncode == 0, done.stderr
                helps[cmd[0]] = done.stdout
            flags = [a for a in cmd[1:] if a.startswith("--")]
            missing = [f for f in flags if f not in helps[cmd[0]]]
            assert not missing, (run.name, missing)


def test_a_run_writes_its_output_and_a_failing_one_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "ok.py").write_text("import sys; print('made', sys.argv[1])\n")
    (tmp_path / "bench" / "bad.py").write_text("raise SystemExit('no luck')\n")
    monkeypatch.chdir(tmp_path)
    ok = BenchRun("tiny", "a tiny run", (("bench/ok.py", "{out}/x.json"),))
    text = ok.run(tmp_path / "out", log=lambda m: None)
    assert f"made {tmp_path / 'out' / 'tiny'}/x.json" in text
    rec = json.loads((tmp_path / "out" / "results-tiny.json").read_text())
    assert rec["rows"][0]["rc"] == 0 and rec["config"]["name"] == "tiny"
    bad = BenchRun("bad", "a failing run", (("bench/bad.py",),))
    with pytest.raises(NeuroplannerError, match="bad: bench/bad.py exited 1: no luck"):
        bad.run(tmp_path / "out", log=lambda m: None)
    gone = BenchRun("gone", "no script", (("bench/none.py",),))
    with pytest.raises(NeuroplannerError, match="not here: run from the repository root"):
        gone.run(tmp_path / "out", log=lambda m: None)
