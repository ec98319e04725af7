"""Datasets -> training tensors, per task: inputs, per-head targets and per-head masks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from neuroplanner.data import npi_traces
from neuroplanner.data.dataset import Dataset
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.model import ModelConfig, PlannerNet, head_loss, predict
from neuroplanner.world.encoding import Head


@dataclass
class Batch:
    """Inputs (B, T, F), and per head a target and a mask (B, T)."""

    x: torch.Tensor
    targets: dict[str, torch.Tensor]
    masks: dict[str, torch.Tensor]
    step_mask: torch.Tensor

    def __len__(self) -> int:
        return self.x.shape[0]

    def select(self, idx: np.ndarray | slice) -> Batch:
        sub = Batch(
            self.x[idx],
            {k: v[idx] for k, v in self.targets.items()},
            {k: v[idx] for k, v in self.masks.items()},
            self.step_mask[idx],
        )
        t = int(sub.step_mask.sum(1).max()) if len(sub) else 0  # drop all-padding tail steps
        return Batch(
            sub.x[:, :t],
            {k: v[:, :t] for k, v in sub.targets.items()},
            {k: v[:, :t] for k, v in sub.masks.items()},
            sub.step_mask[:, :t],
        )


def pointer_slots(meta: dict, memory: bool) -> tuple[tuple[int, int], ...]:
    """The cells a pointer head may copy from, for a discrete swap dataset."""
    return TaskSpec.of_dataset(meta).pointer_slots(memory)


def to_batch(ds: Dataset, split: str, view: str = "flat") -> Batch:
    """The whole split as tensors."""
    a = ds.split(split)
    mask = np.asarray(a["mask"])
    spec = TaskSpec.of_dataset(ds.meta, view)
    if view == "npi":
        tr = npi_traces.trace_arrays(spec.encoding, a)
        m = tr.pop("mask")
        x = tr.pop("x")
        return Batch(
            torch.from_numpy(x),
            {k: torch.from_numpy(v) for k, v in tr.items()},
            {k: torch.from_numpy(m.copy()) for k in tr},
            torch.from_numpy(m),
        )
    if spec.is_swap:
        enc = spec.encoding
        x = enc.encode_obs(np.asarray(a["obs"]))
        action = np.where(mask, np.asarray(a["action"]), 0)
        targets = enc.targets(action, np.asarray(a["args"]))
        masks = {h.name: mask for h in enc.heads}
        if enc.domain.continuous:  # real arguments exist on place steps only
            masks["args"] = mask & (action == enc.place_class)
    else:
        x = np.asarray(a["inputs"])
        targets = {"echo": np.asarray(a["target"])}
        masks = {"echo": mask}
    return Batch(
        torch.from_numpy(np.array(x, dtype=np.float32)),
        {k: torch.from_numpy(np.array(v)) for k, v in targets.items()},
        {k: torch.from_numpy(np.array(v)) for k, v in masks.items()},
        torch.from_numpy(mask.copy()),
    )


def check_compatible(model_cfg: ModelConfig, spec: TaskSpec) -> None:
    """A dataset of another domain, grid or task than the model is refused."""
    if model_cfg.n_input != spec.n_input or tuple(model_cfg.heads) != tuple(spec.heads):
        raise NeuroplannerError(
            f"the data ({spec.describe()}) does not match the model "
            f"(input {model_cfg.n_input}, heads {[f'{h.name}:{h.size}' for h in model_cfg.heads]})"
        )


@torch.no_grad()
def head_metrics(model: PlannerNet, batch: Batch, chunk: int = 2048) -> dict[str, float]:
    """Per-head masked loss and (class heads) accuracy over a whole batch."""
    sums: dict[str, float] = {}
    counts: dict[str, float] = {}
    for lo in range(0, len(batch), chunk):
        b = batch.select(slice(lo, lo + chunk))
        out, _ = model(b.x)
        for head in model.cfg.heads:
            m = b.masks[head.name]
            n = float(m.sum())
            if n == 0:
                continue
            key = head.name
            loss = head_loss(head, out[key], b.targets[key], m)
            sums[f"{key}_loss"] = sums.get(f"{key}_loss", 0.0) + float(loss) * n
            if head.kind == "class":
                ok = (predict(head, out[key]) == b.targets[key]) & m
                sums[f"{key}_acc"] = sums.get(f"{key}_acc", 0.0) + float(ok.sum())
            counts[key] = counts.get(key, 0.0) + n
    return {k: v / counts[k.rsplit("_", 1)[0]] for k, v in sums.items()}


def primary_metric(heads: tuple[Head, ...]) -> str:
    """Early stopping watches the action accuracy (or the first head's)."""
    names = [h.name for h in heads if h.kind == "class"]
    for key in ("action", "call"):
        if key in names:
            return f"{key}_acc"
    return f"{names[0]}_acc" if names else f"{heads[0].name}_loss"
