"""Fault injection in the test suite: one SIGKILL each of ``generate``, ``save`` and ``train``
at a random point, then every later command finishes with the same bytes or refuses with one
line, and the user's files are untouched (``bench/fault_injection.py`` does >= 100 kills)."""

import importlib.util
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
