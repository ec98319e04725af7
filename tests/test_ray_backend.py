"""The Ray backend: the same group on a local Ray instance gives the local backend's tables."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from neuroplanner.data.dataset import GenConfig
from neuroplanner.errors import NeuroplannerError
from neuroplanner.experiments import registry as ex
from neuroplanner.experiments.backends import Backend, ray_init_kwargs

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    """One local Ray instance of 2 CPUs for the whole module (starting Ray takes seconds)."""
    ray.init(**ray_init_kwargs(None, 2))
    yield
    ray.shutdown()


def _tiny() -> ex.Experiment:
    """A tiny echo task (App. A.1.2): no long set and no rollouts, so the test times Ray."""
    return ex.Experiment(
        name="tiny-ray",
        section="A.1.2",
        gen=GenConfig(task="echo-discrete", episodes=60, maxlen=8, delay=2, seed=2),
        model={"core": "lstm", "layers": 1, "units": 8},
        train={"epochs": 3, "batch_size": 8},
        metrics=(ex._acc("test", "accuracy", "accuracy (%)", "100"),),
    )


def _without_timings(table: str) -> str:
    """The table less what a clock measures: the train s column and the wall time."""
    lines = [re.sub(r"\| [^|]* \|$", "|", ln) for ln in table.splitlines() if "wall" not in ln]
    return "\n".join(lines)


def test_ray_backend_gives_the_local_backends_tables(
    local_ray: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    e = _tiny()
    monkeypatch.setitem(ex.EXPERIMENTS, e.name, e)
    quiet = {"log": lambda m: None, "seeds": 2}
    local = ex.reproduce([e.name], tmp_path / "local", backend=Backend("local", 2), **quiet)
    on_ray = ex.reproduce([e.name], tmp_path / "ray", backend=Backend("ray", 2), **quiet)
    assert _without_timings(on_ray) == _without_timings(local)
    rows = [
        json.loads((tmp_path / d / "results-custom-seeds2.json").read_text())["rows"]
        for d in ("local", "ray")
    ]
    for a, b in zip(*rows, strict=True):
        assert {k: v for k, v in a.items() if k != "train_s"} == {
            k: v for k, v in b.items() if k != "train_s"
        }
    assert ray.is_initialized()  # a running instance is reused and left running


def test_ray_workers_run_torch_on_the_threads_asked(local_ray: None) -> None:
    # a lambda travels by value (a worker cannot import this test module)
    threads = Backend("ray", 2, threads=2).map(lambda _: __import__("torch").get_num_threads(), [0])
    assert threads == [2]


def test_an_address_without_the_ray_backend_is_refused() -> None:
    with pytest.raises(NeuroplannerError, match="--backend ray"):
        Backend("local", 2, address="auto")
