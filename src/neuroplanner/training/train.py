"""The training loop (thesis §4.2.2): Adam, small batches, early stopping, checkpoints.

Reads top to bottom: build the model, then for each epoch shuffle (seeded by run seed and
epoch, so a resumed run sees the same batches), step through the batches, measure validation,
keep the best checkpoint and write the epoch's metrics. ``last.safetensors`` holds weights and
optimizer state after every epoch, so ``--resume`` after a kill ends with the same weights.
The epoch history travels inside ``last.safetensors`` too, so checkpoint and history are one
atomic unit: ``metrics.json`` and ``metrics.csv`` are views of it, rewritten on resume. The run
directory is locked while training, and a directory holding anything but a run is refused.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from neuroplanner.data.dataset import Dataset
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import check_out_dir, clean_temps, output_lock, write_json, write_text
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.networks.model import PlannerNet, n_params
from neuroplanner.training.checkpoint import (
    BEST,
    check_shapes,
    load_tensors,
    non_finite,
    read_meta,
    save_checkpoint,
)
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.tensors import Batch, head_metrics, primary_metric, to_batch

LAST = "last.safetensors"
RUN_FORMAT = "neuroplanner-run-1"  # config.json's "format": how a run directory is recognised


def _opt_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], list]:
    sd = opt.state_dict()
    tensors = {
        f"opt.{i}.{k}": (v if torch.is_tensor(v) else torch.tensor(v)).clone()
        for i, st in sd["state"].items()
        for k, v in st.items()
    }
    return tensors, sd["param_groups"]


def _load_opt(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], groups: list) -> None:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, v in tensors.items():
        if key.startswith("opt."):
            _, i, name = key.split(".", 2)
            state.setdefault(int(i), {})[name] = v
    opt.load_state_dict({"state": state, "param_groups": groups})


def _model_tensors(model: PlannerNet) -> dict[str, torch.Tensor]:
    return {f"model.{k}": v.detach().clone() for k, v in model.state_dict().items()}


def train(
    ds: Dataset,
    out: Path,
    model_cfg: ModelConfig | None = None,
    cfg: TrainConfig | None = None,
    resume: bool = False,
    progress: bool = False,
    stop_after: int | None = None,
    view: str = "flat",
) -> dict:
    """Train on ``ds`` into run directory ``out``; returns the best epoch's record.

    ``stop_after`` ends the run after that many epochs as if it had been killed (for tests).
    """
    cfg = cfg or TrainConfig()
    cfg.validate()
    out = check_out_dir(out)
    spec = TaskSpec.of_dataset(ds.meta, view)
    model_cfg = model_cfg or ModelConfig.build(spec, Architecture())
    model_cfg = replace(model_cfg, n_input=spec.n_input, heads=spec.heads)
    unknown = sorted(set(dict(cfg.weights)) - {h.name for h in model_cfg.heads})
    if unknown:
        raise NeuroplannerError(
            f"loss weight for unknown head {unknown[0]!r}: "
            f"the heads are {[h.name for h in model_cfg.heads]}"
        )
    with output_lock(out, "--out"):
        check_run_dir(out)
        if (out / BEST).exists() and not resume:
            raise NeuroplannerError(
                f"{out} already holds a run: pass --resume or choose another --out"
            )
        clean_temps(out)  # temp files of a killed run: ours by name, under our lock
        _check_size(model_cfg)
        return _train(ds, out, model_cfg, cfg, resume, progress, stop_after, view, spec)


def _train(
    ds: Dataset,
    out: Path,
    model_cfg: ModelConfig,
    cfg: TrainConfig,
    resume: bool,
    progress: bool,
    stop_after: int | None,
    view: str,
    spec: TaskSpec,
) -> dict:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    model = PlannerNet(model_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    key = primary_metric(model_cfg.heads) if cfg.monitor == "action" else "mean_acc"
    state: dict[str, Any] = {
        "epoch": 0,
        "best": [-math.inf, -math.inf],
        "best_epoch": 0,
        "stale": 0,
        "history": [],
    }
    if resume and (out / LAST).exists():
        state = _resume(out, model, opt, model_cfg, cfg, ds)
        if state["history"]:  # the views of the checkpoint's history, whatever a kill left
            _write_history(out, state["history"])
    train_b, val_b = to_batch(ds, "train", view), to_batch(ds, "val", view)
    if len(train_b) == 0 or len(val_b) == 0:
        raise NeuroplannerError("the dataset needs at least one train and one validation episode")
    base_meta = {
        "model": model_cfg.to_dict(),
        "encoding": spec.describe(),
        "train": asdict(cfg),
        "data": {
            "fingerprint": ds.fingerprint,
            "config": ds.meta["config"],
            "task": ds.meta["task"],
            "path": None if ds.path is None else str(ds.path),
        },
        "n_params": n_params(model),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", {"format": RUN_FORMAT, **base_meta})
    weights = dict(cfg.weights)
    board = _tensorboard(out)
    bar = tqdm(total=cfg.epochs, initial=state["epoch"], desc="epochs", disable=not progress)
    epochs_run = 0
    while state["epoch"] < cfg.epochs and state["stale"] < cfg.patience:
        t0 = time.perf_counter()
        train_loss = _epoch(model, opt, train_b, cfg, state["epoch"], weights)
        bad = non_finite(dict(model.state_dict()))
        if bad:
            raise NeuroplannerError(
                f"training diverged in epoch {state['epoch'] + 1}: weight {bad} became NaN or "
                f"inf: lower --lr; {out} keeps the checkpoints of epoch {state['epoch']}"
            )
        model.eval()
        tr = head_metrics(model, train_b)
        va = head_metrics(model, val_b)
        accs = [v for k, v in va.items() if k.endswith("_acc")]
        va["mean_acc"] = sum(accs) / max(1, len(accs))
        score = _score(va, key)
        state["epoch"] += 1
        rec = {
            "epoch": state["epoch"],
            "seconds": round(time.perf_counter() - t0, 3),
            "train/loss": train_loss,
            **{f"train/{k}": v for k, v in tr.items()},
            **{f"val/{k}": v for k, v in va.items()},
        }
        state["history"].append(rec)
        meta = {**base_meta, "epoch": state["epoch"], "metrics": rec}
        if score > state["best"]:
            state.update(best=score, best_epoch=state["epoch"], stale=0)
            save_checkpoint(out / BEST, _model_tensors(model), meta)
        else:
            state["stale"] += 1
        opt_t, groups = _opt_tensors(opt)
        save_checkpoint(
            out / LAST,
            {**_model_tensors(model), **opt_t},
            {
                **meta,
                "optimizer_groups": groups,
                "loop": _loop_state(state),
                "history": state["history"],
            },
        )
        _write_history(out, state["history"])
        if board is not None:
            for k, v in rec.items():
                if k != "epoch":
                    board.add_scalar(k, v, rec["epoch"])
        bar.update(1)
        bar.set_postfix({key: f"{va[key]:.4f}"})
        epochs_run += 1
        if stop_after is not None and epochs_run >= stop_after:
            break
    bar.close()
    if board is not None:
        board.close()
    best = state["history"][state["best_epoch"] - 1] if state["history"] else {}
    summary = {"best_epoch": state["best_epoch"], "epochs": state["epoch"], "best": best}
    write_json(out / "summary.json", summary)
    return summary


def train_run(
    data: Path,
    out: Path,
    arch: Architecture,
    cfg: TrainConfig,
    *,
    view: str = "flat",
    resume: bool = False,
    progress: bool = False,
) -> dict:
    """``neuroplanner train``: load the dataset at ``data``, resolve ``arch`` against it, train
    into ``out`` and draw the training curves; returns :func:`train`'s summary."""
    from neuroplanner.data.dataset import load
    from neuroplanner.plots import training_curves

    out = check_out_dir(out)
    if not Path(data).exists():
        raise NeuroplannerError(f"no dataset at {data}: run `neuroplanner generate` first")
    arch.validate()
    cfg.validate()
    ds = load(data)
    model_cfg = ModelConfig.build(TaskSpec.of_dataset(ds.meta, view), arch)
    with output_lock(out, "--out"):  # the curves too: nobody else writes the run meanwhile
        summary = train(ds, out, model_cfg, cfg, resume=resume, progress=progress, view=view)
        history = json.loads((out / "metrics.json").read_text())
        training_curves(history, out, title=str(out))
    return summary


def _score(val: dict[str, float], key: str) -> list[float]:
    """Higher is better: the watched metric, ties broken by the total validation loss (so a
    saturated action accuracy, as in the error-free tasks, still lets the arguments improve)."""
    loss = sum(v for k, v in val.items() if k.endswith("_loss"))
    return [round(val[key], 9) if key.endswith("_acc") else -val[key], -loss]


def _tensorboard(out: Path) -> Any:  # a SummaryWriter, or None
    """TensorBoard event files in ``out/tb`` when the tensorboard package is installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(out / "tb"))


def _jsonable(obj: object) -> object:
    return json.loads(json.dumps(obj))


def _loop_state(state: dict) -> dict:
    return {k: state[k] for k in ("epoch", "best", "best_epoch", "stale")}


def _resume(
    out: Path,
    model: PlannerNet,
    opt: torch.optim.Optimizer,
    model_cfg: ModelConfig,
    cfg: TrainConfig,
    ds: Dataset,
) -> dict:
    meta = read_meta(out / LAST)
    if meta["model"] != _jsonable(model_cfg.to_dict()) or meta["train"] != _jsonable(asdict(cfg)):
        raise NeuroplannerError(f"{out} was started with another model or training config")
    if meta["data"]["fingerprint"] != ds.fingerprint:
        raise NeuroplannerError(f"{out} was trained on another dataset")
    check_shapes(out / LAST, model_cfg)
    tensors = load_tensors(out / LAST)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    _load_opt(opt, tensors, meta["optimizer_groups"])
    loop = meta["loop"]
    history = meta.get("history")
    if history is None:  # a checkpoint from before the history moved into it
        try:
            history = json.loads((out / "metrics.json").read_text())
        except (OSError, ValueError):
            history = []
    if len(history) < loop["epoch"]:
        raise NeuroplannerError(
            f"{out}/{LAST} is from epoch {loop['epoch']} but only {len(history)} epochs of "
            "history survive: start again with another --out"
        )
    return {**loop, "history": history[: loop["epoch"]]}


RUN_FILES = ("config.json", "metrics.json", "metrics.csv", "summary.json", BEST, LAST, "tb")


MAX_PARAMS = 100_000_000  # ~1.2 GB with Adam's two moments: far past what this task needs


def _check_size(model_cfg: ModelConfig) -> None:
    """Count the parameters on the meta device (nothing allocated) before building the model."""
    with torch.device("meta"):
        n = n_params(PlannerNet(model_cfg))
    if n > MAX_PARAMS:
        raise NeuroplannerError(
            f"the network would have {n:,} parameters (at most {MAX_PARAMS:,}): "
            "use fewer --units or --layers"
        )


def check_run_dir(out: Path) -> None:
    """Refuse ``out`` when it holds a file by a name training writes (config.json, metrics.csv,
    a checkpoint, a curve) that is not from a run of this program: training writes file by
    file, so a user's other files beside the run are safe, but one of these would be replaced."""
    if not out.exists() or is_run_dir(out):
        return
    clash = [
        e
        for e in sorted(os.listdir(out))
        if e in RUN_FILES or (e.startswith("curves_") and e.endswith(".png"))
    ]
    if clash:
        raise NeuroplannerError(
            f"{out} holds {clash[0]}, which is not from a neuroplanner run and training would "
            "replace it: choose another --out"
        )


def is_run_dir(out: Path) -> bool:
    """A run directory of this program: config.json with the run format (or, from before the
    format field, the keys every run's config.json has)."""
    try:
        cfg = json.loads((out / "config.json").read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(cfg, dict):
        return False
    legacy = {"model", "encoding", "train", "data", "n_params"}
    return cfg.get("format") == RUN_FORMAT or ("format" not in cfg and legacy <= set(cfg))


def _epoch(
    model: PlannerNet,
    opt: torch.optim.Optimizer,
    data: Batch,
    cfg: TrainConfig,
    epoch: int,
    weights: dict[str, float],
) -> float:
    model.train()
    for group in opt.param_groups:  # a pure function of the epoch, so resume stays exact
        group["lr"] = _lr(cfg, epoch)
    order = np.random.default_rng([cfg.seed, epoch]).permutation(len(data))
    total = 0.0
    for lo in range(0, len(order), cfg.batch_size):
        b = data.select(order[lo : lo + cfg.batch_size])
        _, loss = model(b.x, b.targets, b.masks, weights)
        value = float(loss.detach())
        if not math.isfinite(value):
            raise NeuroplannerError(
                f"training diverged in epoch {epoch + 1}: the loss is {value} at batch "
                f"{lo // cfg.batch_size + 1}: lower --lr or the --weights; the run directory "
                f"keeps the checkpoints of epoch {epoch}"
            )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += value * len(b)
    return total / len(order)


def _lr(cfg: TrainConfig, epoch: int) -> float:
    if cfg.schedule == "cosine":
        return cfg.lr * 0.5 * (1 + math.cos(math.pi * epoch / cfg.epochs))
    return cfg.lr


def _write_history(out: Path, history: list[dict]) -> None:
    write_json(out / "metrics.json", history)
    cols = list(history[0])
    lines = [",".join(cols)] + [",".join(str(r.get(c, "")) for c in cols) for r in history]
    write_text(out / "metrics.csv", "\n".join(lines) + "\n")
