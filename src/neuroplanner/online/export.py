"""ONNX export of the stepping model: (observation, state...) -> (head logits..., new state...)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_path, check_out_file
from neuroplanner.networks.model import PlannerNet
from neuroplanner.training.checkpoint import load_model


class Stepper(nn.Module):
    """``PlannerNet.step`` with flat tensor inputs and outputs, as ONNX wants them."""

    def __init__(self, model: PlannerNet) -> None:
        super().__init__()
        self.model = model
        self.head_names = [h.name for h in model.cfg.heads]

    def forward(self, x: torch.Tensor, *state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out, new = self.model.step(x, tuple(state))
        return (*[out[n] for n in self.head_names], *new)


def state_names(model: PlannerNet) -> list[str]:
    core = model.cfg.core
    rec = {"lstm": ["h", "c"], "gru": ["h"], "mlp": []}[core]
    return [*rec, "first_obs", "seen"]


def export_onnx(run: Path, path: Path, *, overwrite: bool = False) -> dict:
    """Write the ONNX file and check it against torch on random inputs (tolerance 1e-5)."""
    import warnings

    if Path(path).exists() and not overwrite:
        raise NeuroplannerError(f"{path} exists: remove it or choose another path")
    check_out_file(path, "--onnx")
    try:
        import onnxruntime as ort
    except ImportError:
        raise NeuroplannerError("export needs onnx: pip install 'neuroplanner[onnx]'") from None
    model, _ = load_model(run)
    stepper = Stepper(model).eval()
    names = state_names(model)
    x = torch.rand(1, model.cfg.n_input)
    state = model.initial_state(1)
    inputs = ["obs", *names]
    outputs = [*stepper.head_names, *[f"{n}_out" for n in names]]
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on batch-1 RNN export
        torch.onnx.export(
            stepper,
            (x, *state),
            str(tmp),
            input_names=inputs,
            output_names=outputs,
            dynamo=False,
            opset_version=17,
        )
        diff = parity(stepper, ort.InferenceSession(str(tmp)), inputs)
        if not diff <= 1e-5:
            what = "is NaN or inf" if math.isinf(diff) else f"differs from torch by {diff:.2e}"
            raise NeuroplannerError(f"the ONNX output {what} (must be within 1e-5): not written")
    return {"inputs": inputs, "outputs": outputs, "max_abs_diff": diff}


@torch.no_grad()
def parity(stepper: Stepper, sess: Any, inputs: list[str], steps: int = 20, seed: int = 0) -> float:
    """Max |onnx - torch| / max(1, |torch|) over ``steps`` random observations, state carried.

    Relative above 1 because logits reach ~30, where float32 itself resolves only ~4e-6.
    """
    g = torch.Generator().manual_seed(seed)
    model = stepper.model
    state = model.initial_state(1)
    onnx_state = [s.numpy() for s in state]
    worst = 0.0
    n_heads = len(stepper.head_names)
    for _ in range(steps):
        x = (torch.rand(1, model.cfg.n_input, generator=g) > 0.8).float()
        ref = stepper(x, *state)
        got = sess.run(None, {k: v for k, v in zip(inputs, [x.numpy(), *onnx_state], strict=True)})
        worst = max(worst, *(_rel_err(r.numpy(), o) for r, o in zip(ref, got, strict=True)))
        state, onnx_state = tuple(ref[n_heads:]), got[n_heads:]
    return worst


def _rel_err(ref: np.ndarray, got: np.ndarray) -> float:
    """Relative error; infinite when either side holds NaN or inf, so that a NaN output never
    passes (``max`` over NaN comparisons would silently drop it)."""
    if not (np.isfinite(ref).all() and np.isfinite(got).all()):
        return math.inf
    return float((np.abs(ref - got) / np.maximum(1.0, np.abs(ref))).max())
