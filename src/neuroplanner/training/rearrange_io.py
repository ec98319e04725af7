"""The rearrangement planner's files: its checkpoint (the one format: the header inside
``weights.safetensors``, ``config.json`` a copy with the training record; format 1 read and
converted) and its decision dataset (``decisions.safetensors`` + ``meta.json``). Safetensors and
JSON only: nothing is unpickled."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from neuroplanner.data.rearrange import (
    N_EXTRA,
    Example,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_path, write_json
from neuroplanner.training.checkpoint import HEADER, checked_weights, locate, read_header
from neuroplanner.training.rearrange_config import RearrangeConfig
from neuroplanner.training.recipe import Net, net_of
from neuroplanner.world.domain import State, Task

WEIGHTS, CONFIG = "weights.safetensors", "config.json"
DATA, DATA_META, DATA_FORMAT = "decisions.safetensors", "meta.json", "neuroplanner-decisions-1"


# --- checkpoints -------------------------------------------------------------------------------
FORMAT = "neuroplanner-rearrange-2"


def header(net: Net, cfg: RearrangeConfig, data: str | None = None) -> dict:
    """The checkpoint header (the one format: a JSON object in the safetensors file): the
    family, the design, the model and training configs (the seed among them) and where it came
    from. Nothing in it depends on the clock, so the same seed writes the same bytes."""
    return {
        "format": FORMAT,
        "family": "rearrange",
        "design": net.cfg.to_dict()["design"],
        "model": net.cfg.to_dict(),
        "train": {**asdict(cfg), "cubes": list(cfg.cubes)},
        "provenance": {"data": data, "recipe": "neuroplanner.training.rearrange"},
    }


def save(out: Path, net: Net, cfg: RearrangeConfig, record: dict) -> None:
    """``weights.safetensors`` with its header, then ``config.json`` (the header again, for a
    reader, and the training record with its timings)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    head = header(net, cfg, record.get("data"))
    tensors = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    with atomic_path(out / WEIGHTS) as tmp:
        save_file(tensors, str(tmp), metadata={HEADER: json.dumps(head)})
    write_json(out / CONFIG, {**head, "record": record})


def load(path: Path | str) -> tuple[Net, dict]:
    """A saved planner network and its header; one line for anything else. A bare name means
    the model shipped inside the package. The header inside ``weights.safetensors`` is the
    truth (``config.json`` beside it is a copy for a reader); a model of format 1 (no header,
    ``config.json`` only) is read from its ``config.json``. Every tensor is checked against
    the header's shapes and for finiteness in float32 before the network sees it."""
    path = given = Path(path)
    path = locate(path)
    if path.is_file() and path.name == WEIGHTS:
        path = path.parent
    if not (path / WEIGHTS).is_file():
        raise NeuroplannerError(
            f"{given} holds no rearrangement model ({WEIGHTS}): train one with "
            "`neuroplanner train --task rearrange --out DIR`"
        )
    meta = read_header(path / WEIGHTS)
    if meta is None:
        meta = _format1(path)
    if meta.get("format") != FORMAT or not isinstance(meta.get("model"), dict):
        raise NeuroplannerError(
            f"{path / WEIGHTS}: header format {meta.get('format')!r}, want {FORMAT}"
        )
    train = meta.get("train")
    grid = train.get("grid") if isinstance(train, dict) else None
    if type(grid) is not int or not 2 <= grid <= 4096:
        raise NeuroplannerError(f"{path / WEIGHTS}: the header's training grid is {grid!r}")
    with torch.device("meta"):
        want = net_of(meta["model"]).state_dict()
    net = net_of(meta["model"])
    net.load_state_dict(checked_weights(path / WEIGHTS, want), strict=True)
    net.eval()
    return net, meta


def _format1(path: Path) -> dict:
    """The header of a format-1 model (weights without one): its ``config.json``, checked."""
    try:
        meta = json.loads((path / CONFIG).read_text())
    except (OSError, ValueError, RecursionError) as e:
        raise NeuroplannerError(f"{path / CONFIG} is no readable model config: {e}") from None
    if not isinstance(meta, dict) or meta.get("format") != "neuroplanner-rearrange-1":
        raise NeuroplannerError(f"{path / CONFIG} is not a rearrangement model config")
    model = meta.get("model")
    design = model.get("design") if isinstance(model, dict) else None
    return {**meta, "format": FORMAT, "family": "rearrange", "design": design}


def convert(path: Path | str) -> None:
    """Rewrite the format-1 model directory ``path`` in the one format: the same tensors,
    byte for byte, now with the header inside ``weights.safetensors``; ``config.json`` keeps
    its training record. (How the shipped models of ``models/`` were converted.)"""
    path = Path(path)
    net, meta = load(path)
    record = meta.get("record", {})
    head = {k: meta[k] for k in ("format", "family", "design", "model", "train")}
    head["provenance"] = {
        "data": record.get("data"),
        "recipe": "neuroplanner.training.rearrange",
        "converted_from": "neuroplanner-rearrange-1",
    }
    tensors = load_file(str(path / WEIGHTS))
    with atomic_path(path / WEIGHTS) as tmp:
        save_file(tensors, str(tmp), metadata={HEADER: json.dumps(head)})
    write_json(path / CONFIG, {**head, "record": record})


def refuse_files(out: Path) -> None:
    if out.is_dir() and any(out.iterdir()):
        raise NeuroplannerError(
            f"--out {out} already holds files: choose a new directory (nothing is overwritten)"
        )


def decision_arrays(examples: Sequence[Example]) -> dict[str, torch.Tensor]:
    """Tasks, states and label masks padded to the largest N (NaN: held or padding)."""
    b, n = len(examples), max(e.task.n_cubes for e in examples)
    width = max(len(e.label) for e in examples)
    start = np.full((b, n, 2), np.nan, np.float32)
    goal = np.full((b, n, 2), np.nan, np.float32)
    pos = np.full((b, n, 2), np.nan, np.float32)
    temp = np.zeros((b, 2), np.float32)
    held = np.full(b, -1, np.int64)
    cubes = np.zeros(b, np.int64)
    label = np.zeros((b, width), np.bool_)
    for i, e in enumerate(examples):
        k = e.task.n_cubes
        cubes[i] = k
        start[i, :k], goal[i, :k] = e.task.start, e.task.goal
        temp[i] = e.task.temp
        for c, p in enumerate(e.state.positions):
            if p is not None:
                pos[i, c] = p
        held[i] = -1 if e.state.held is None else e.state.held
        label[i, : len(e.label)] = e.label
    arrays: dict[str, np.ndarray] = {"start": start, "goal": goal, "pos": pos, "temp": temp}
    arrays |= {"held": held, "cubes": cubes, "label": label}
    return {k: torch.from_numpy(v) for k, v in arrays.items()}


def _points(row: np.ndarray, k: int) -> tuple[tuple[float, float], ...]:
    return tuple((float(x), float(y)) for x, y in row[:k])


def load_decisions(path: Path | str) -> tuple[list[Example], dict]:
    """The examples of a decision dataset and its generating config; the labels are the
    stored ones (safetensors only: nothing is unpickled)."""
    path = Path(path)
    if not (path / DATA_META).is_file() or not (path / DATA).is_file():
        raise NeuroplannerError(
            f"{path} holds no decision dataset ({DATA} + {DATA_META}): write one with "
            "`neuroplanner generate --task rearrange --out DIR`"
        )
    meta = json.loads((path / DATA_META).read_text())
    if meta.get("format") != DATA_FORMAT:
        raise NeuroplannerError(f"{path / DATA_META} is not a rearrangement decision dataset")
    a = {k: v.numpy() for k, v in load_file(str(path / DATA)).items()}
    out = []
    for i in range(len(a["cubes"])):
        k = int(a["cubes"][i])
        task = Task(
            _points(a["start"][i], k),
            _points(a["goal"][i], k),
            (float(a["temp"][i, 0]), float(a["temp"][i, 1])),
        )
        h = int(a["held"][i])
        positions = tuple(None if c == h else p for c, p in enumerate(_points(a["pos"][i], k)))
        state = State(positions, None if h < 0 else h)
        out.append(Example(task, state, a["label"][i, : 2 * k + 1 + N_EXTRA].copy()))
    if len(out) != meta.get("decisions"):
        raise NeuroplannerError(f"{path} holds {len(out)} decisions, meta.json says otherwise")
    return out, meta
