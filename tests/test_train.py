import json
from pathlib import Path

import pytest
import torch

from neuroplanner.data.dataset import Dataset, GenConfig, generate, load
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.training.checkpoint import load_model, load_tensors, read_meta
from neuroplanner.training.train import TrainConfig, train


def _cfgs(ds: Dataset) -> tuple[ModelConfig, TrainConfig]:
    model = ModelConfig.build(ds.spec, Architecture(layers=1, units=16))
    return model, TrainConfig(batch_size=8, epochs=4, patience=10, seed=1)


def test_training_lowers_the_loss_and_writes_a_self_describing_run(
    tiny_data: Path, tmp_path: Path
) -> None:
    ds = load(tiny_data)
    mc, tc = _cfgs(ds)
    summary = train(ds, tmp_path / "r", mc, tc)
    hist = json.loads((tmp_path / "r/metrics.json").read_text())
    assert hist[-1]["train/loss"] < hist[0]["train/loss"]
    assert (tmp_path / "r/metrics.csv").read_text().startswith("epoch,")
    meta = read_meta(tmp_path / "r")
    assert meta["data"]["fingerprint"] == ds.fingerprint and meta["model"]["units"] == 16
    assert summary["epochs"] == 4 and summary["best"] == hist[summary["best_epoch"] - 1]


def test_resumed_run_ends_with_the_same_weights(tiny_data: Path, tmp_path: Path) -> None:
    ds = load(tiny_data)
    mc, tc = _cfgs(ds)
    train(ds, tmp_path / "full", mc, tc)
    train(ds, tmp_path / "cut", mc, tc, stop_after=2)  # "killed" after two epochs
    train(ds, tmp_path / "cut", mc, tc, resume=True)
    a, b = (
        load_tensors(tmp_path / "full/last.safetensors"),
        load_tensors(tmp_path / "cut/last.safetensors"),
    )
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_existing_run_is_not_overwritten(tiny_run: Path) -> None:
    before = (tiny_run / "best.safetensors").read_bytes()
    dsx = generate(GenConfig(episodes=20))
    mc, tc = _cfgs(dsx)
    with pytest.raises(NeuroplannerError, match="already holds a run"):
        train(dsx, tiny_run, mc, tc)
    assert (tiny_run / "best.safetensors").read_bytes() == before


def test_checkpoint_of_another_shape_or_corrupt_is_refused(tiny_run: Path, tmp_path: Path) -> None:
    from neuroplanner.training.checkpoint import save_checkpoint

    meta = read_meta(tiny_run)
    meta["model"]["units"] = 32
    save_checkpoint(tmp_path / "bad.safetensors", load_tensors(tiny_run), meta)
    with pytest.raises(NeuroplannerError, match="does not fit"):
        load_model(tmp_path / "bad.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"\x00" * 64)
    with pytest.raises(NeuroplannerError, match="not a readable"):
        load_model(tmp_path / "junk.safetensors")


def test_zero_batch_size_is_refused(tiny_data: Path, tmp_path: Path) -> None:
    ds = load(tiny_data)
    mc, _ = _cfgs(ds)
    with pytest.raises(NeuroplannerError, match="batch size"):
        train(ds, tmp_path / "r", mc, TrainConfig(batch_size=0))
