"""The typed contract: one TaskSpec from dataset metadata and from checkpoint metadata."""

from pathlib import Path

import pytest

from neuroplanner.data.dataset import GenConfig, generate, load
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError


@pytest.mark.parametrize(
    "spec",
    [
        TaskSpec(),
        TaskSpec(grid=6, continuous=True),
        TaskSpec(view="npi"),
        TaskSpec(task="echo-variable", grid=8),
        TaskSpec(task="echo"),
    ],
)
def test_a_checkpoint_rebuilds_the_spec_it_was_trained_for(spec: TaskSpec) -> None:
    assert TaskSpec.of_checkpoint({"encoding": spec.describe()}) == spec


def test_a_run_stores_its_datasets_spec(tiny_data: Path, tiny_run: Path) -> None:
    from neuroplanner.online.planner import load_planner
    from neuroplanner.training.checkpoint import read_meta

    spec = load(tiny_data).spec
    meta = read_meta(tiny_run)
    assert TaskSpec.of_checkpoint(meta) == spec
    assert meta["model"]["n_input"] == spec.n_input == 61
    assert load_planner(tiny_run).spec == spec


@pytest.mark.parametrize("task", ["echo", "echo-single", "echo-discrete", "echo-variable"])
def test_echo_specs_fit_their_data(task: str) -> None:
    ds = generate(GenConfig(task=task, episodes=10, maxlen=8, delay=2, grid=5))
    spec = ds.spec
    assert ds.arrays["inputs"].shape[-1] == spec.n_input
    (head,) = spec.heads
    if head.kind == "class":
        assert int(ds.arrays["target"].max()) < head.size


def test_views_and_tasks_that_do_not_exist_are_refused() -> None:
    with pytest.raises(NeuroplannerError, match="no npi view"):
        TaskSpec(task="echo", view="npi")
    with pytest.raises(NeuroplannerError, match="unknown view"):
        TaskSpec(view="tree")
    with pytest.raises(NeuroplannerError, match="pointer"):
        TaskSpec(continuous=True).pointer_slots(memory=False)
