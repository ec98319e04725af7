"""Fault injection in the test suite: one SIGKILL each of ``generate``, ``save`` and ``train``
at a random point, then every later command finishes with the same bytes or refuses with one
line, and the user's files are untouched (``bench/fault_injection.py`` does >= 100 kills)."""

import importlib.util
import os
import shutil
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "fault_injection.py"


def test_killed_commands_resume_to_the_same_bytes_or_refuse_with_one_line() -> None:
    spec = importlib.util.spec_from_file_location("fault_injection", BENCH)
    assert spec is not None and spec.loader is not None
    faults = importlib.util.module_from_spec(spec)
    sys.modules["fault_injection"] = faults  # its dataclasses look their module up there
    spec.loader.exec_module(faults)
    rep = faults.run(kills=3, seed=7, episodes=5000)
    assert rep.total_kills == 3 and rep.failures == []


VICTIM = """
import sys
sys.path.insert(0, {src!r})
from neuroplanner.cli import main
import neuroplanner.training.rearrange  # everything imported up front
print("ready", flush=True)
sys.exit(main({argv!r}))
"""


def test_a_killed_rearrangement_generate_leaves_nothing_or_a_whole_dataset(
    tmp_path: Path,
) -> None:
    """Issue 22: a SIGKILL anywhere in ``generate --task rearrange`` leaves no folder or the
    whole dataset (it is written through a temp directory), and the same command then
    finishes or refuses with one line, leaving exactly one dataset and no temp directory."""
    import contextlib
    import io
    import random
    import subprocess
    import time

    from neuroplanner.cli import main
    from neuroplanner.training.rearrange import load_decisions

    src = str(BENCH.parents[1] / "src")
    out = tmp_path / "x"
    argv = ["generate", "--task", "rearrange", "--out", str(out), "--cubes", "1-2"]
    argv += ["--random-states", "400", "--expert-episodes", "20", "--seed", "1"]
    rng = random.Random(7)
    for _ in range(2):
        code = VICTIM.format(src=src, argv=argv)
        victim = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        assert victim.stdout is not None and victim.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 1.5))
        victim.kill()
        victim.wait()
        victim.stdout.close()
        existed = out.exists()
        if existed:  # the kill came after the rename: the dataset is whole
            load_decisions(out)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(argv)
        assert (rc, len(err.getvalue().strip().splitlines())) == ((2, 1) if existed else (0, 0))
        assert sorted(os.listdir(tmp_path)) == ["x"]  # no temp directory, no lock file
        _, meta = load_decisions(out)
        assert meta["config"]["seed"] == 1
        shutil.rmtree(out)
