"""Self-describing checkpoints: safetensors weights with the JSON metadata in the header.

Never a pickle. The header carries the model config, the encoding (what a planner needs to turn
observations into inputs), the dataset fingerprint, the training config, the epoch and metrics.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_path
from neuroplanner.networks.model import ModelConfig, PlannerNet

FORMAT = "neuroplanner-checkpoint-1"
BEST = "best.safetensors"


def save_checkpoint(path: Path, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    meta = {"format": FORMAT, **meta}
    with atomic_path(path) as tmp:
        save_file(
            {k: v.contiguous() for k, v in tensors.items()},
            str(tmp),
            metadata={"neuroplanner": json.dumps(meta)},
        )


def resolve(path: Path) -> Path:
    """A run directory means its best checkpoint."""
    path = Path(path)
    if path.is_dir():
        path = path / BEST
    if not path.exists():
        raise NeuroplannerError(f"no checkpoint at {path}: train one with `neuroplanner train`")
    return path


def read_meta(path: Path) -> dict:
    path = resolve(path)
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = (f.metadata() or {}).get("neuroplanner")
    except (SafetensorError, OSError, ValueError) as e:
        raise NeuroplannerError(f"{path} is not a readable safetensors file: {e}") from None
    if raw is None:
        raise NeuroplannerError(f"{path} is not a neuroplanner checkpoint (no metadata)")
    meta = json.loads(raw)
    if meta.get("format") != FORMAT:
        raise NeuroplannerError(f"{path}: checkpoint format {meta.get('format')!r}, want {FORMAT}")
    return meta


def load_tensors(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(resolve(path)))
    except (SafetensorError, OSError, ValueError) as e:
        raise NeuroplannerError(f"{path} is corrupt: {e}") from None


def load_model(path: Path) -> tuple[PlannerNet, dict]:
    """The network and its metadata; a checkpoint of another shape fails with a clear message."""
    meta = read_meta(path)
    model = PlannerNet(ModelConfig.from_dict(meta["model"]))
    tensors = {
        k[len("model.") :]: v for k, v in load_tensors(path).items() if k.startswith("model.")
    }
    try:
        model.load_state_dict(tensors, strict=True)
    except RuntimeError as e:
        first = str(e).strip().splitlines()
        detail = first[1].strip() if len(first) > 1 else first[0]
        raise NeuroplannerError(
            f"{resolve(path)} does not fit its model config: {detail}"
        ) from None
    model.eval()
    return model, meta
