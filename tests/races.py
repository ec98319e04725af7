"""Two commands racing for one output: the shared referee of the two-writer tests."""

from __future__ import annotations

import subprocess
from collections.abc import Mapping, Sequence


def race(cmds: Sequence[Sequence[str]], env: Mapping[str, str]) -> int:
    """Start both commands at once and wait for them; exactly one must succeed (exit 0) and
    the other be refused in one line (exit 2). Returns which won, 1 or 2."""
    procs = [subprocess.Popen(c, stderr=subprocess.PIPE, text=True, env=env) for c in cmds]
    results = [(p.wait(), p.stderr.read()) for p in procs]  # type: ignore[union-attr]
    assert sorted(rc for rc, _ in results) == [0, 2], results
    loser = next(err for rc, err in results if rc == 2)
    assert len(loser.strip().splitlines()) == 1, loser
    return 1 if results[0][0] == 0 else 2
