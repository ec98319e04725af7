"""Batched training: every member is the run it would be alone, to float tolerance."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from neuroplanner.data.dataset import load
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.training import native
from neuroplanner.training.batched import _StackedLSTMLayer, train_batched
from neuroplanner.training.checkpoint import load_tensors
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.train import train

TOL = {"rtol": 1e-4, "atol": 1e-5}


def _model(ds, **kw) -> ModelConfig:
    arch = Architecture(**{"layers": 2, "units": 16, **kw})
    return ModelConfig.build(TaskSpec.of_dataset(ds.meta), arch)


def _same_run(a: Path, b: Path) -> None:
    """Weights, Adam moments, history and best epoch of two run directories agree."""
    ta, tb = load_tensors(a / "last.safetensors"), load_tensors(b / "last.safetensors")
    assert ta.keys() == tb.keys()
    for k in ta:
        torch.testing.assert_close(ta[k], tb[k], **TOL, msg=k)
    ha = json.loads((a / "metrics.json").read_text())
    hb = json.loads((b / "metrics.json").read_text())
    assert len(ha) == len(hb)
    for ra, rb in zip(ha, hb, strict=True):
        for k in ra:
            if k != "seconds":
                assert ra[k] == pytest.approx(rb[k], rel=1e-4, abs=1e-5), k
    sa = json.loads((a / "summary.json").read_text())
    sb = json.loads((b / "summary.json").read_text())
    assert sa["best_epoch"] == sb["best_epoch"] and sa["epochs"] == sb["epochs"]


@pytest.mark.parametrize(
    "model", [{"core": "lstm"}, {"core": "mlp", "memory": True, "units": 32}], ids=["lstm", "mlp"]
)
def test_each_member_equals_its_run_alone(tiny_data: Path, tmp_path: Path, model: dict) -> None:
    ds = load(tiny_data)
    mc = _model(ds, **model)
    cfgs = [
        TrainConfig(batch_size=4, epochs=3, seed=1),
        TrainConfig(batch_size=4, epochs=3, seed=2, weights=(("arg_x", 0.5),)),
        TrainConfig(batch_size=4, epochs=3, seed=7, monitor="all"),
    ]
    for k, c in enumerate(cfgs):
        train(ds, tmp_path / f"alone{k}", mc, c)
    train_batched(ds, [tmp_path / f"stack{k}" for k in range(3)], mc, cfgs)
    for k in range(3):
        _same_run(tmp_path / f"alone{k}", tmp_path / f"stack{k}")


def test_a_member_that_stops_leaves_the_others_unchanged(tiny_data: Path, tmp_path: Path) -> None:
    ds = load(tiny_data)
    mc = _model(ds)
    cfgs = [TrainConfig(batch_size=8, epochs=e, seed=s) for s, e in ((3, 1), (4, 4), (5, 2))]
    for k, c in enumerate(cfgs):
        train(ds, tmp_path / f"alone{k}", mc, c)
    summaries = train_batched(ds, [tmp_path / f"stack{k}" for k in range(3)], mc, cfgs)
    assert [s["epochs"] for s in summaries] == [1, 4, 2]
    for k in range(3):
        _same_run(tmp_path / f"alone{k}", tmp_path / f"stack{k}")


def test_batched_resume_goes_on_from_runs_cut_at_different_epochs(
    tiny_data: Path, tmp_path: Path
) -> None:
    ds = load(tiny_data)
    mc = _model(ds)
    cfgs = [TrainConfig(batch_size=8, epochs=4, seed=s) for s in (1, 2, 3)]
    for k, c in enumerate(cfgs):
        train(ds, tmp_path / f"alone{k}", mc, c)
    cut = [tmp_path / f"cut{k}" for k in range(3)]
    train(ds, cut[0], mc, cfgs[0], stop_after=1)  # "killed" after one epoch
    train(ds, cut[1], mc, cfgs[1], stop_after=2)
    train(ds, cut[2], mc, cfgs[2])  # finished
    train_batched(ds, cut, mc, cfgs, resume=True)
    for k in range(3):
        _same_run(tmp_path / f"alone{k}", cut[k])


def test_a_batched_run_cut_by_stop_after_resumes_to_the_same_weights(
    tiny_data: Path, tmp_path: Path
) -> None:
    ds = load(tiny_data)
    mc = _model(ds)
    cfgs = [TrainConfig(batch_size=8, epochs=3, seed=s) for s in (1, 2)]
    whole = [tmp_path / f"whole{k}" for k in range(2)]
    cut = [tmp_path / f"cut{k}" for k in range(2)]
    train_batched(ds, whole, mc, cfgs)
    train_batched(ds, cut, mc, cfgs, stop_after=1)
    assert [len(json.loads((c / "metrics.json").read_text())) for c in cut] == [1, 1]
    train_batched(ds, cut, mc, cfgs, resume=True, stop_after=1)
    train_batched(ds, cut, mc, cfgs, resume=True)
    for k in range(2):
        _same_run(whole[k], cut[k])


# the C source built for no particular CPU: the loops the compiler vectorises, no AVX-512 code
PORTABLE = ("-O2", "-fno-trapping-math", "-fPIC", "-shared")


@pytest.mark.parametrize("path", ["native", "portable", "torch"])
def test_stacked_lstm_gradients_equal_nn_lstm(path: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every recurrence (C for this CPU, C for any CPU, and torch where no compiler is found)
    gives nn.LSTM's outputs and gradients; the C ones, told each row's length, also every
    gradient of rows cut short."""
    if path != "torch" and not native.available():
        pytest.skip("no C compiler here: the torch path is the one in use")
    if path == "portable":
        lib = native.load(os.environ.get("CC") or "cc", PORTABLE)
        monkeypatch.setattr(native, "_library", lambda: lib)
    torch.manual_seed(0)
    nets = [torch.nn.LSTM(5, 8, 1, batch_first=True) for _ in range(3)]
    x = torch.randn(3, 2, 6, 5)  # (K, B, T, F)
    lengths = torch.tensor([[6, 3], [1, 6], [4, 5]], dtype=torch.int32)
    stacked = [
        torch.stack([getattr(n, f"{w}_l0") for n in nets]).detach()
        for w in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")
    ]
    stacked = [w.requires_grad_() for w in stacked]
    rows = None if path == "torch" else lengths
    out = _StackedLSTMLayer.apply(x.transpose(1, 2).contiguous(), *stacked, rows)  # (K, T, B, U)
    steps = torch.arange(6)[None, :, None] < lengths[:, None, :]  # (K, T, B): the rows' steps
    probe = torch.randn_like(out) * steps[..., None]
    (out * probe).sum().backward()
    for k, n in enumerate(nets):
        y, _ = n(x[k])  # (B, T, U)
        kept = steps[k].transpose(0, 1)[..., None]
        torch.testing.assert_close(y * kept, out[k].transpose(0, 1) * kept, **TOL)
        (y * probe[k].transpose(0, 1)).sum().backward()
        for w, s in zip(("weight_ih", "weight_hh", "bias_ih", "bias_hh"), stacked, strict=True):
            torch.testing.assert_close(getattr(n, f"{w}_l0").grad, s.grad[k], **TOL)


def test_batched_training_is_the_same_on_both_recurrences(
    tiny_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not native.available():
        pytest.skip("no C compiler here: the torch path is the one in use")
    ds = load(tiny_data)
    mc = _model(ds)
    cfgs = [TrainConfig(batch_size=4, epochs=2, seed=s) for s in (1, 2)]
    train_batched(ds, [tmp_path / f"c{k}" for k in range(2)], mc, cfgs)
    monkeypatch.setattr(native, "available", lambda: False)
    train_batched(ds, [tmp_path / f"t{k}" for k in range(2)], mc, cfgs)
    for k in range(2):
        _same_run(tmp_path / f"c{k}", tmp_path / f"t{k}")


def test_members_that_cannot_share_a_stack_are_refused(tiny_data: Path, tmp_path: Path) -> None:
    ds = load(tiny_data)
    mc = _model(ds)
    outs = [tmp_path / "a", tmp_path / "b"]
    with pytest.raises(NeuroplannerError, match="differ only in"):
        train_batched(ds, outs, mc, [TrainConfig(lr=1e-3), TrainConfig(lr=1e-2)])
    with pytest.raises(NeuroplannerError, match="lstm and mlp"):
        train_batched(ds, outs, replace(mc, core="gru"), [TrainConfig(), TrainConfig(seed=1)])
    with pytest.raises(NeuroplannerError, match="distinct run directory"):
        train_batched(ds, [outs[0], outs[0]], mc, [TrainConfig(), TrainConfig(seed=1)])


def test_without_a_compiler_the_torch_path_is_used(tmp_path: Path) -> None:
    assert native.load(str(tmp_path / "no-such-cc"), native.FLAGS) is None
    env = {**os.environ, "NEUROPLANNER_NATIVE": "0"}
    probe = "from neuroplanner.training import native; print(native.available())"
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


def test_the_c_recurrence_refuses_shapes_it_would_read_past() -> None:
    if not native.available():
        pytest.skip("no C compiler here: the torch path is the one in use")
    zx, w_t = torch.zeros(2, 3, 4, 20), torch.zeros(2, 5, 20)
    ok = torch.full((2, 4), 3, dtype=torch.int32)
    native.lstm_forward(zx, w_t, ok)  # (K, T, B, 4U) = (2, 3, 4, 20), U = 5
    for bad_args in (
        (zx, w_t, ok.long()),  # lengths not int32
        (zx, w_t, ok[:, :3]),  # lengths of another batch
        (zx, torch.zeros(2, 4, 20), ok),  # weights of another width
        (zx.double(), w_t, ok),  # not float32
        (torch.zeros(2, 3, 4, 40)[..., ::2], w_t, ok),  # not contiguous
    ):
        with pytest.raises(ValueError, match="native LSTM"):
            native.lstm_forward(*bad_args)
