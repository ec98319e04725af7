"""The expert is optimal: its cost formula and its choices held to optimal classical planners
(pyperplan A* with LM-cut on 201 tasks, Fast Downward's optimal search on a few more).

States are drawn the ways a closed loop reaches them: task starts, uniformly random legal
states (a cube held, cubes on the buffer and on other cubes' goals), and states midway through
episodes with failures and disturbances; on small dense grids (3x3 .. 5x5) where crowding bites.
See :func:`neuroplanner.baselines.rearrange_pddl.check_optimality` for what is checked.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from neuroplanner.baselines.rearrange_pddl import (
    check_optimality,
    parse_action,
    problem_pddl,
    proof_cases,
)
from neuroplanner.world.domain import Domain, State, Task, place

SRC = Path(__file__).resolve().parents[1] / "src"


PROOF = """
import json, sys
from pathlib import Path
from neuroplanner.baselines.rearrange_pddl import check_optimality, proof_cases
print(json.dumps(check_optimality("pyperplan", proof_cases(201, seed=2026), Path(sys.argv[1]))))
"""


def test_expert_is_optimal_against_pyperplan_astar_lmcut(tmp_path: Path) -> None:
    # pyperplan breaks ties between equally good actions in set order, i.e. by the process's
    # string hash seed; how often it differs from the expert (second_calls, 2 to 38 of 201 seen)
    # follows it, so the check runs in a child with a fixed seed: the same cases, every time.
    env = {**os.environ, "PYTHONHASHSEED": "0", "PYTHONPATH": str(SRC)}
    run = subprocess.run(
        [sys.executable, "-c", PROOF, str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.splitlines()[-1])
    assert out["mismatches"] == []
    assert out["tasks"] >= 200 and out["states_on_plans"] > 5 * out["tasks"]
    # the hard states are all well represented
    assert min(out["held"], out["buffer_occupied"], out["after_failures"]) >= 15, out
    assert out["second_calls"] >= 20  # the expert often differs from the planner and is tested


def test_expert_is_optimal_against_fast_downward(tmp_path: Path) -> None:
    pytest.importorskip("up_fast_downward")
    out = check_optimality("fd", proof_cases(5, seed=7), tmp_path)
    assert out["mismatches"] == [] and out["tasks"] == 5


def test_a_wrong_cost_would_be_caught(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from neuroplanner.world import rearrange

    real = rearrange.optimal_cost
    monkeypatch.setattr(rearrange, "optimal_cost", lambda d, t, s: real(d, t, s) + 1)
    out = check_optimality("pyperplan", proof_cases(3, seed=1), tmp_path)
    assert out["mismatches"]


def test_problem_pddl_from_a_state_with_a_held_cube() -> None:
    d = Domain(3)
    task = Task(start=((0.0, 0.0), (1.0, 0.0)), goal=((1.0, 0.0), (0.0, 0.0)), temp=(2.0, 2.0))
    text = problem_pddl(d, task, State((None, (1.0, 0.0)), held=0))
    assert "(holding A)" in text and "(at B c1_0)" in text and "(clear c0_0)" in text
    assert "(at A c1_0) (at B c0_0) (handempty)" in text
    assert parse_action("(place A c2_1)", 2) == place(2.0, 1.0)
