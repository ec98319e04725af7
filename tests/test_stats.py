"""Figures over seeds: spread, pooled closed loop, the thesis's targets, reproduce --seeds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from neuroplanner.data.dataset import GenConfig
from neuroplanner.evaluation.rollout import wilson
from neuroplanner.experiments import registry as ex
from neuroplanner.experiments.stats import Spread, aggregate, pooled_success, thesis_target
from neuroplanner.training.checkpoint import load_tensors


def test_spread_is_mean_sample_sd_and_range_without_nans() -> None:
    s = Spread((96.0, 97.0, 98.0, math.nan))
    assert (s.mean, s.sd, s.low, s.high) == (97.0, 1.0, 96.0, 98.0)
    assert s.mean_sd() == "97 ± 1" and s.range() == "96-98"
    assert math.isnan(Spread((5.0,)).sd) and Spread((5.0,)).mean_sd() == "5"


def test_closed_loop_success_pools_every_episode_of_every_seed() -> None:
    p = pooled_success([{"success": 50.0, "episodes": 10}, {"success": 100.0, "episodes": 10}])
    lo, hi = wilson(15, 20)
    assert p["successes"] == 15 and p["episodes"] == 20 and p["success"] == 75.0
    assert p["ci_low"] == round(lo, 3) and p["ci_high"] == round(hi, 3)


def test_only_a_plain_number_is_a_thesis_target() -> None:
    assert thesis_target("97.3") == 97.3 and thesis_target("100") == 100.0
    assert thesis_target("< 97.3") is None and thesis_target("~97") is None
    assert thesis_target("not measured") is None


def _tiny(name: str = "tiny") -> ex.Experiment:
    return ex.Experiment(
        name=name,
        section="4.2.5",
        gen=GenConfig(episodes=40, seed=2),
        model={"core": "lstm", "layers": 1, "units": 8},
        train={"epochs": 2, "batch_size": 8},
        metrics=(
            ex._acc("test", "action_acc", ex.ACT, "50"),
            ex._acc("closed_p0.2", "success", ex.CLOSED, "not measured"),
        ),
        closed_loop=(0.2,),
        closed_episodes=10,
    )


def test_aggregate_counts_seeds_reaching_the_thesis_on_test_and_validation() -> None:
    e = _tiny()
    closed = {"success": 40.0, "episodes": 10}
    res = {
        ("tiny", 2): {"test": {"action_acc": 49.0}, "val": {"action_acc": 51.0}},
        ("tiny", 3): {"test": {"action_acc": 60.0}, "val": {"action_acc": 55.0}},
    }
    for r in res.values():
        r.update({"closed_p0.2": closed, "best_epoch": 1, "train_seconds": 1.0})
    act, loop = aggregate([e], res, {"tiny": (2, 3)})
    assert act["reach"] == "1/2 test, 2/2 val" and act["values"] == [49.0, 60.0]
    assert act["ours"] == "54.5 ± 7.778" and act["validation"] == "53 ± 2.828"
    assert loop["pooled"]["successes"] == 8 and loop["pooled"]["episodes"] == 20


@pytest.fixture()
def tiny_registry(monkeypatch: pytest.MonkeyPatch) -> ex.Experiment:
    e = _tiny()
    monkeypatch.setitem(ex.EXPERIMENTS, "tiny", e)
    monkeypatch.setattr(
        "neuroplanner.evaluation.metrics.long_set_config",
        lambda meta, episodes=1000: GenConfig(
            episodes=10, p=0.45, maxlen=100, seed=4, split=(0.0, 0.0, 1.0)
        ),
    )
    return e


def test_reproduce_seeds_batches_them_and_keeps_the_single_seed_run(
    tiny_registry: ex.Experiment, tmp_path: Path
) -> None:
    ex.reproduce(["tiny"], tmp_path / "one", jobs=1, log=lambda m: None)
    table = ex.reproduce(["tiny"], tmp_path / "three", jobs=1, log=lambda m: None, seeds=3)
    assert "| tiny | 4.2.5 |" in table and "| 2,3,4 |" in table and " ± " in table
    data = json.loads((tmp_path / "three/results-custom-seeds3.json").read_text())
    assert data["seeds"] == {"tiny": [2, 3, 4]}
    row = data["rows"][0]
    assert len(row["values"]) == 3 and len(row["val_values"]) == 3
    variants = [tiny_registry.with_seed(s) for s in (2, 3, 4)]
    assert variants[0] is tiny_registry  # seed 2 is the experiment's own run
    for v in variants:
        timing = json.loads(
            (tmp_path / "three/runs" / v.run_key / "train_seconds.json").read_text()
        )
        assert timing["batched_with"] == 3
    alone = load_tensors(tmp_path / "one/runs" / tiny_registry.run_key / "best.safetensors")
    stacked = load_tensors(tmp_path / "three/runs" / tiny_registry.run_key / "best.safetensors")
    for k in alone:
        torch.testing.assert_close(alone[k], stacked[k], rtol=1e-4, atol=1e-5)
    pooled = data["rows"][1]["pooled"]
    assert pooled["episodes"] == 30 and f"{pooled['episodes']} episodes" in table
