"""The one loader: every family through ``load_policy``, and every checkpoint checked at the
door (shapes against the header, finiteness in the dtype the model runs in, no pickle, a header
that describes a model) with one ``NeuroplannerError`` line."""

from __future__ import annotations

import json
import pickle
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.online.loader import MODELS, load_policy
from neuroplanner.online.planner import Planner
from neuroplanner.online.rearrange import RearrangePlanner
from neuroplanner.training.checkpoint import HEADER, family, shipped
from neuroplanner.training.rearrange import convert
from neuroplanner.world.domain import Domain
from neuroplanner.world.rearrange import random_task

SWAP = shipped("swap-memory")
FILES = {
    "swap": ("swap-memory", "best.safetensors"),
    "rearrange": ("rearrange", "weights.safetensors"),
}


def _copy(tmp: Path, fam: str) -> tuple[Path, Path, dict[str, torch.Tensor], str]:
    """A copy of the shipped model of ``fam``: its dir, its weights file, tensors, header."""
    name, weights = FILES[fam]
    d = tmp / f"{fam}-copy"
    shutil.copytree(shipped(name), d)
    with safe_open(str(d / weights), framework="pt") as f:
        head = (f.metadata() or {})[HEADER]
    return d, d / weights, load_file(str(d / weights)), head


def _write(path: Path, tensors: dict[str, torch.Tensor], head: str | None) -> None:
    save_file(tensors, str(path), metadata=None if head is None else {HEADER: head})


def test_every_family_loads_through_the_one_loader() -> None:
    assert set(MODELS) >= {"swap", "rearrange"}
    assert family("swap-memory") == "swap" and family("rearrange") == "rearrange"
    assert isinstance(load_policy("swap-memory"), Planner)
    assert isinstance(load_policy(SWAP / "best.safetensors"), Planner)
    pl = load_policy("rearrange-continuous")
    assert isinstance(pl, RearrangePlanner) and pl.domain.continuous
    assert load_policy("rearrange", grid=16).domain.grid == 16


@pytest.mark.parametrize("where", ["/nonexistent/foo", "models/nothing-here"])
def test_a_path_with_no_model_is_one_line(where: str) -> None:
    with pytest.raises(NeuroplannerError, match="no such path") as e:
        load_policy(where)
    assert "\n" not in str(e.value) and "shipped model" in str(e.value)


def test_the_shipped_rearrangement_models_are_in_the_one_format() -> None:
    for name in ("rearrange", "rearrange-continuous", "rearrange-deepset", "rearrange-flat"):
        with safe_open(str(shipped(name) / "weights.safetensors"), framework="pt") as f:
            head = json.loads((f.metadata() or {})[HEADER])
        assert head["format"] == "neuroplanner-rearrange-2" and head["family"] == "rearrange"
        assert head["design"] == head["model"]["design"] and "seed" in head["train"]


def test_a_format_1_model_loads_and_converts_to_the_same_tensors_and_decisions(
    tmp_path: Path,
) -> None:
    d, weights, tensors, head = _copy(tmp_path, "rearrange")
    _write(weights, tensors, None)  # format 1: no header, config.json says what it is
    meta = json.loads(head)
    (d / "config.json").write_text(json.dumps({**meta, "format": "neuroplanner-rearrange-1"}))
    old, new = load_policy(d), load_policy("rearrange")
    rng = np.random.default_rng(3)
    tasks = [random_task(Domain(10), 4, rng) for _ in range(50)]
    states = [t.initial_state for t in tasks]
    assert old.act_batch(tasks, states) == new.act_batch(tasks, states)
    convert(d)
    after = load_file(str(weights))
    assert after.keys() == tensors.keys() and all(
        torch.equal(after[k], tensors[k]) for k in tensors
    )
    assert json.loads((d / "config.json").read_text())["format"] == "neuroplanner-rearrange-2"


def _nan(t: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    k = next(iter(t))
    t = dict(t)
    t[k] = t[k].clone()
    t[k].view(-1)[0] = float("nan")
    return t


def _huge64(t: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Finite in float64, infinite in the float32 the model runs in."""
    return {k: v.double() * 1e300 if v.is_floating_point() else v for k, v in t.items()}


def _shape(t: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    k = next(k for k, v in t.items() if v.dim() == 2)
    return {**t, k: torch.zeros(t[k].shape[0] + 1, t[k].shape[1])}


BAD_TENSORS: dict[str, tuple[Callable[[dict], dict], str]] = {
    "a NaN weight": (_nan, "NaN or inf values in torch.float32"),
    "float64 weights finite only in float64": (_huge64, "NaN or inf values in torch.float32"),
    "a weight of another shape": (_shape, "does not fit its model config"),
}


@pytest.mark.parametrize("fam", sorted(FILES))
@pytest.mark.parametrize("case", sorted(BAD_TENSORS))
def test_bad_weights_are_refused_in_every_family(tmp_path: Path, fam: str, case: str) -> None:
    d, weights, tensors, head = _copy(tmp_path, fam)
    edit, says = BAD_TENSORS[case]
    _write(weights, edit(tensors), head)
    with pytest.raises(NeuroplannerError, match=says) as e:
        load_policy(d)
    assert "\n" not in str(e.value)


def _pickle(path: Path) -> None:
    path.write_bytes(pickle.dumps({"weights": [1.0, 2.0]}))


@pytest.mark.parametrize("fam", sorted(FILES))
def test_a_pickle_named_as_the_weights_is_refused_unread(tmp_path: Path, fam: str) -> None:
    d, weights, _, _ = _copy(tmp_path, fam)
    _pickle(weights)
    with pytest.raises(NeuroplannerError) as e:
        load_policy(d)
    assert "\n" not in str(e.value)


def _deep(n: int) -> str:
    return "[" * n + "]" * n


BAD_HEADERS: dict[str, Callable[[dict], str]] = {
    "not JSON": lambda h: "{not json",
    "not an object": lambda h: "[1, 2]",
    "deeply nested": lambda h: (
        json.dumps({**h, "data": "x"})[:-1] + ', "x": ' + _deep(50_000) + "}"
    ),
    "model of another width": lambda h: json.dumps(
        {**h, "model": {**h["model"], ("hidden" if "hidden" in h["model"] else "units"): 64}}
    ),
    "model sizes of the wrong type": lambda h: json.dumps(
        {**h, "model": {k: ("a" if k != "design" else v) for k, v in h["model"].items()}}
    ),
    "unknown design": lambda h: json.dumps({**h, "model": {**h["model"], "design": "nope"}}),
    "data not a dict": lambda h: json.dumps({**h, "data": "nope", "train": "nope"}),
}


@pytest.mark.parametrize("fam", sorted(FILES))
@pytest.mark.parametrize("case", sorted(BAD_HEADERS))
def test_bad_headers_are_one_line_in_every_family(tmp_path: Path, fam: str, case: str) -> None:
    d, weights, tensors, head = _copy(tmp_path, fam)
    _write(weights, tensors, BAD_HEADERS[case](json.loads(head)))
    with pytest.raises(NeuroplannerError) as e:
        load_policy(d)
    assert "\n" not in str(e.value)


def test_an_edited_format_1_config_is_refused(tmp_path: Path) -> None:
    d, weights, tensors, head = _copy(tmp_path, "rearrange")
    _write(weights, tensors, None)
    meta = json.loads(head)
    meta["model"]["hidden"] = 64
    (d / "config.json").write_text(json.dumps({**meta, "format": "neuroplanner-rearrange-1"}))
    with pytest.raises(NeuroplannerError, match="does not fit its model config"):
        load_policy(d)


@pytest.mark.parametrize("pointer", [[[1]], [["a", "b"]], "x"])
def test_a_swap_header_pointer_of_another_shape_is_one_line(tmp_path: Path, pointer) -> None:
    d, weights, tensors, head = _copy(tmp_path, "swap")
    h = json.loads(head)
    h["model"]["pointer"] = pointer
    _write(weights, tensors, json.dumps(h))
    with pytest.raises(NeuroplannerError) as e:
        load_policy(d)
    assert "\n" not in str(e.value)


def test_a_nan_rearrangement_model_is_refused_by_rollout(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from neuroplanner.cli import main

    d, weights, tensors, head = _copy(tmp_path, "rearrange")
    _write(weights, _nan(tensors), head)
    rc = main(["rollout", str(d), "--cubes", "4", "--episodes", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and "NaN or inf" in err and len(err.strip().splitlines()) == 1


def test_the_one_loader_reads_the_shipped_blocksworld_model() -> None:
    """The stacking family is one line of MODELS: its shipped model loads by bare name."""
    from neuroplanner.online.loader import MODELS, load_policy

    assert "blocksworld" in MODELS
    assert load_policy("blocksworld").name == "atoms:blocksworld"


# --- the two-arm family: no shipped model, so a tiny one trained here --------------------------
@pytest.fixture(scope="module")
def twoarms_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from neuroplanner.training.twoarms import TwoArmTrainConfig, train_to

    out = tmp_path_factory.mktemp("twoarms") / "m"
    cfg = TwoArmTrainConfig(episodes=2, dagger_rounds=0, epochs=1, cubes=(1, 2), hidden=8)
    train_to(out, cfg)
    return out


def _twoarms_copy(tmp: Path, model: Path) -> tuple[Path, Path, dict[str, torch.Tensor], str]:
    d = tmp / "two-arms-copy"
    shutil.copytree(model, d)
    weights = d / "weights.safetensors"
    with safe_open(str(weights), framework="pt") as f:
        head = (f.metadata() or {})[HEADER]
    return d, weights, load_file(str(weights)), head


def test_the_two_arm_model_is_in_the_one_format_and_loads_through_the_one_loader(
    twoarms_model: Path, tmp_path: Path
) -> None:
    from neuroplanner.online.twoarms import TwoArmsPlanner
    from neuroplanner.training.twoarms import TwoArmTrainConfig, train_to
    from neuroplanner.world.twoarms import TwoArmDomain

    assert family(twoarms_model) == "two-arms" and "two-arms" in MODELS
    _, _, _, head = _twoarms_copy(tmp_path, twoarms_model)
    meta = json.loads(head)
    assert meta["family"] == "two-arms" and meta["provenance"]["seed"] == 0
    pol = load_policy(twoarms_model, domain=TwoArmDomain(grid=6, split=0.5))
    assert isinstance(pol, TwoArmsPlanner) and pol.domain.grid == 6
    again = tmp_path / "again"  # same seed, same bytes
    train_to(
        again, TwoArmTrainConfig(episodes=2, dagger_rounds=0, epochs=1, cubes=(1, 2), hidden=8)
    )
    w = "weights.safetensors"
    assert (again / w).read_bytes() == (twoarms_model / w).read_bytes()


def test_a_two_arm_model_of_format_1_still_loads(twoarms_model: Path, tmp_path: Path) -> None:
    from neuroplanner.training.twoarms import load

    d, weights, tensors, head = _twoarms_copy(tmp_path, twoarms_model)
    _write(weights, tensors, None)  # format 1: no header, the config beside
    old = {**json.loads(head), "format": "neuroplanner-twoarms-1"}
    (d / "config.json").write_text(json.dumps(old))
    assert family(d) == "two-arms"
    net, _ = load(d)
    want, _ = load(twoarms_model)
    assert all(
        torch.equal(a, b)
        for a, b in zip(net.state_dict().values(), want.state_dict().values(), strict=True)
    )


@pytest.mark.parametrize("case", sorted(BAD_TENSORS))
def test_bad_two_arm_weights_are_refused(twoarms_model: Path, tmp_path: Path, case: str) -> None:
    d, weights, tensors, head = _twoarms_copy(tmp_path, twoarms_model)
    edit, says = BAD_TENSORS[case]
    _write(weights, edit(tensors), head)
    with pytest.raises(NeuroplannerError, match=says) as e:
        load_policy(d)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("case", [*sorted(BAD_HEADERS), "a pickle"])
def test_bad_two_arm_headers_are_one_line(twoarms_model: Path, tmp_path: Path, case: str) -> None:
    d, weights, tensors, head = _twoarms_copy(tmp_path, twoarms_model)
    if case == "a pickle":
        _pickle(weights)
    else:
        _write(weights, tensors, BAD_HEADERS[case](json.loads(head)))
    with pytest.raises(NeuroplannerError) as e:
        load_policy(d)
    assert "\n" not in str(e.value)
