"""The training loop (thesis §4.2.2): Adam, small batches, early stopping, checkpoints.

Reads top to bottom: build the model, then for each epoch shuffle (seeded by run seed and
epoch, so a resumed run sees the same batches), step through the batches, measure validation,
keep the best checkpoint and write the epoch's metrics. ``last.safetensors`` holds weights and
optimizer state after every epoch, so ``--resume`` after a kill ends with the same weights.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from neuroplanner.data.dataset import Dataset
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import write_json, write_text
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.networks.model import PlannerNet, n_params
from neuroplanner.training.checkpoint import BEST, load_tensors, read_meta, save_checkpoint
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.tensors import Batch, head_metrics, primary_metric, to_batch

LAST = "last.safetensors"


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
    out = Path(out)
    spec = TaskSpec.of_dataset(ds.meta, view)
    model_cfg = model_cfg or ModelConfig.build(spec, Architecture())
    model_cfg = replace(model_cfg, n_input=spec.n_input, heads=spec.heads)
    if (out / BEST).exists() and not resume:
        raise NeuroplannerError(f"{out} already holds a run: pass --resume or choose another --out")
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    model = PlannerNet(model_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    key = primary_metric(model_cfg.heads) if cfg.monitor == "action" else "mean_acc"
    state = {"epoch": 0, "best": [-math.inf, -math.inf], "best_epoch": 0, "stale": 0, "history": []}
    if resume and (out / LAST).exists():
        state = _resume(out, model, opt, model_cfg, cfg, ds)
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
        },
        "n_params": n_params(model),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", base_meta)
    weights = dict(cfg.weights)
    board = _tensorboard(out)
    bar = tqdm(total=cfg.epochs, initial=state["epoch"], desc="epochs", disable=not progress)
    epochs_run = 0
    while state["epoch"] < cfg.epochs and state["stale"] < cfg.patience:
        t0 = time.perf_counter()
        train_loss = _epoch(model, opt, train_b, cfg, state["epoch"], weights)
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
            {**meta, "optimizer_groups": groups, "loop": _loop_state(state)},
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

    if not Path(data).exists():
        raise NeuroplannerError(f"no dataset at {data}: run `neuroplanner generate` first")
    arch.validate()
    cfg.validate()
    ds = load(data)
    model_cfg = ModelConfig.build(TaskSpec.of_dataset(ds.meta, view), arch)
    summary = train(ds, out, model_cfg, cfg, resume=resume, progress=progress, view=view)
    history = json.loads((Path(out) / "metrics.json").read_text())
    training_curves(history, Path(out), title=str(out))
    return summary


def _score(val: dict[str, float], key: str) -> list[float]:
    """Higher is better: the watched metric, ties broken by the total validation loss (so a
    saturated action accuracy, as in the error-free tasks, still lets the arguments improve)."""
    loss = sum(v for k, v in val.items() if k.endswith("_loss"))
    return [round(val[key], 9) if key.endswith("_acc") else -val[key], -loss]


def _tensorboard(out: Path):  # noqa: ANN202 - a SummaryWriter, or None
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
    tensors = load_tensors(out / LAST)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    _load_opt(opt, tensors, meta["optimizer_groups"])
    history = json.loads((out / "metrics.json").read_text())
    loop = meta["loop"]
    return {**loop, "history": history[: loop["epoch"]]}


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
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += float(loss.detach()) * len(b)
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
