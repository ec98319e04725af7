"""Shared tiny fixtures: datasets and runs small enough to build in seconds."""

from __future__ import annotations

from pathlib import Path

import pytest

from neuroplanner.data.dataset import GenConfig, generate, save


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data") / "tiny"
    save(generate(GenConfig(episodes=60, seed=3)), out)
    return out


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory, tiny_data: Path) -> Path:
    from neuroplanner.data.dataset import load
    from neuroplanner.networks.config import Architecture, ModelConfig
    from neuroplanner.training.config import TrainConfig
    from neuroplanner.training.train import train

    ds = load(tiny_data)
    run = tmp_path_factory.mktemp("runs") / "tiny"
    train(
        ds,
        run,
        ModelConfig.build(ds.spec, Architecture(layers=1, units=16)),
        TrainConfig(batch_size=8, epochs=2, seed=0),
    )
    return run
