"""The classical replanners as rearrangement policies, and the latency bench's plumbing."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from neuroplanner.baselines.rearrange_replan import fd_replanner, pyperplan_replanner
from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.loop import run_episode
from neuroplanner.world.domain import DONE, Domain, State
from neuroplanner.world.rearrange_env import RearrangeEnv


def test_pyperplan_replanner_finishes_under_failures_and_disturbances() -> None:
    env = RearrangeEnv(cubes=3, grid=3, p=0.3, q=0.1)
    pol = pyperplan_replanner(env.domain)
    for seed in range(2):
        ep = run_episode(pol, env, seed)
        assert ep.success and ep.inapplicable == 0
        assert pol.last_seconds > 0.0


def test_fast_downward_replanner_finishes() -> None:
    pytest.importorskip("up_fast_downward")
    env = RearrangeEnv(cubes=1, grid=3, p=0.0)
    ep = run_episode(fd_replanner(env.domain), env, seed=0)
    assert ep.success and ep.actions[-1] == DONE and ep.steps <= 3


def test_replanner_needs_the_task_and_the_grid() -> None:
    pol = pyperplan_replanner(Domain(3))
    with pytest.raises(NeuroplannerError):
        pol.act(State(((0.0, 0.0),)))
    with pytest.raises(NeuroplannerError):
        pyperplan_replanner(Domain(10, continuous=True))


def test_replan_bench_measures_and_plots(tmp_path: Path) -> None:
    path = Path(__file__).parents[1] / "bench" / "bench_replan_rearrange.py"
    spec = importlib.util.spec_from_file_location("bench_replan_rearrange", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench
    spec.loader.exec_module(bench)
    rows = bench.measure(("pyperplan",), ns=(1, 2), grid=3, decisions=2, limit_s=1e-9)
    assert [r["n_cubes"] for r in rows] == [1]  # stopped after the first N past the limit
    assert rows[0]["median_s"] > 0
    out = bench.plot(rows, tmp_path / "p.png", extra=[{**rows[0], "planner": "network"}])
    assert out.stat().st_size > 1000
