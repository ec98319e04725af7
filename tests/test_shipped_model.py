"""Smoke test of the shipped default model, models/swap-memory: what the README promises of it."""

from pathlib import Path

import numpy as np
import pytest

from neuroplanner.evaluation.closed_loop import run_episodes, swap_condition
from neuroplanner.evaluation.policies import NetworkPolicy
from neuroplanner.online.planner import load_planner
from neuroplanner.training.checkpoint import shipped
from neuroplanner.world.domain import FailureModel
from neuroplanner.world.env import CubeSwap

SHIPPED = shipped("swap-memory")  # inside the package, as a wheel installs it


def test_its_fast_path_decides_as_its_batch_path() -> None:
    one = load_planner(SHIPPED, shield=True, batch=1)
    many = load_planner(SHIPPED, shield=True, batch=3)
    env = CubeSwap(p=0.45)
    obs, _ = env.reset(seed=7)
    for step in range(200):
        a = one.act(obs)
        b = many.act_batch(np.stack([obs] * 3))
        assert all(d.action == a for d in b), step
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset(seed=8 + step)
            one.reset()
            many.reset()


def test_it_completes_every_swap_of_a_few_hundred_at_p_045() -> None:
    planner = load_planner(SHIPPED, shield=False, batch=300)
    recs = run_episodes(NetworkPolicy(planner), swap_condition(FailureModel(0.45), 300, 10_000))
    assert sum(r.failures for r in recs) > 300  # the failures were real
    assert all(r.success for r in recs)
    assert all(r.steps == r.expert_steps for r in recs)  # in exactly the expert's steps


def test_its_onnx_export_matches_torch(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    from neuroplanner.online.export import export_onnx

    info = export_onnx(SHIPPED, tmp_path / "m.onnx")
    assert info["inputs"] == ["obs", "first_obs", "seen"]
    assert info["max_abs_diff"] <= 1e-5
