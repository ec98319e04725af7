"""Per-step (teacher-forced) metrics, counted the way the thesis counts and the stricter ways.

"all steps" includes the steps whose argument target is the "no argument" class, as the
thesis's 99.5 % does; "place steps" counts only the steps where an argument matters.
``place_step_acc`` is the whole decision on place steps: action Place and the right cell;
``step_acc`` and ``sequence_exact`` judge the decision a planner would execute (the action, and
on place steps the cell), so they equal what the online planner API scores.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from neuroplanner.data.dataset import Dataset, GenConfig, generate
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.networks.model import PlannerNet, predict
from neuroplanner.training.tensors import Batch, check_compatible, to_batch

LONG_SEED = 4_270_000  # the fixed seed of the §4.2.7 generalization set, disjoint from training


@torch.no_grad()
def predictions(
    model: PlannerNet, batch: Batch, chunk: int = 1024, progress: str | None = None
) -> dict[str, np.ndarray]:
    """Per-head decisions over the whole batch, padded to its full length; ``progress`` names a
    progress bar over the episodes (in chunks of 100 then; a test holds the chunking neutral)."""
    t_full = batch.x.shape[1]
    outs: dict[str, list[np.ndarray]] = {h.name: [] for h in model.cfg.heads}
    chunk = 100 if progress else chunk
    starts = range(0, len(batch), chunk)
    if progress:
        starts = tqdm(starts, desc=progress, unit_scale=chunk, unit="ep")
    for lo in starts:
        x = batch.x[lo : lo + chunk]
        out, _ = model(x)
        for h in model.cfg.heads:
            p = predict(h, out[h.name]).numpy()
            pad = [(0, 0), (0, t_full - p.shape[1])] + [(0, 0)] * (p.ndim - 2)
            outs[h.name].append(np.pad(p, pad))
            if h.name in ("arg_x", "arg_y"):  # the best real cell: what a planner would emit
                cell = out[h.name][..., : model.cfg.cell_width].argmax(-1).numpy()
                outs.setdefault(f"{h.name}_cell", []).append(np.pad(cell, pad))
    return {k: np.concatenate(v) for k, v in outs.items()}


def _pct(ok: np.ndarray, m: np.ndarray) -> float:
    n = int(m.sum())
    return round(100.0 * float((ok & m).sum()) / n, 3) if n else float("nan")


def evaluate_batch(
    model: PlannerNet, meta: dict, batch: Batch, progress: str | None = None
) -> dict:
    """Metrics for one batch of episodes (see module docstring for what each counts)."""
    pred = predictions(model, batch, progress=progress)
    mask = batch.step_mask.numpy()
    tg = {k: v.numpy() for k, v in batch.targets.items()}
    n_ep = int(len(batch))
    res: dict = {"episodes": n_ep, "steps": int(mask.sum())}
    spec = TaskSpec.of_checkpoint(meta)
    if not spec.is_swap:
        (head,) = model.cfg.heads
        m = batch.masks[head.name].numpy()
        if head.kind == "class":
            res["accuracy"] = _pct(pred[head.name] == tg[head.name], m)
        else:
            err = np.abs(pred[head.name][..., 0] - tg[head.name])[m]
            res.update(
                mean_abs_error=float(err.mean()),
                max_abs_error=float(err.max()),
                within_0_01=round(100 * float((err < 0.01).mean()), 3),
            )
        return res
    enc = spec.encoding
    act_ok = pred["action"] == tg["action"]
    place = mask & (tg["action"] == enc.place_class)
    res["action_acc"] = _pct(act_ok, mask)
    if enc.domain.continuous:
        err = np.abs(pred["args"] - tg["args"])  # (B, T, 2)
        e = err[place]
        w = enc.domain.cell_width
        res.update(
            args_mean_abs_error=round(float(e.mean()), 5),
            args_max_abs_error=round(float(e.max()), 5),
            args_within_cell_pct=round(100 * float((e < w).all(-1).mean()), 3),
        )
        arg_ok = (err < w).all(-1) | ~place
    else:
        x_ok, y_ok = pred["arg_x"] == tg["arg_x"], pred["arg_y"] == tg["arg_y"]
        arg_ok = x_ok & y_ok
        cell_ok = (pred["arg_x_cell"] == tg["arg_x"]) & (pred["arg_y_cell"] == tg["arg_y"])
        res.update(
            arg_x_acc_all_steps=_pct(x_ok, mask),
            arg_y_acc_all_steps=_pct(y_ok, mask),
            args_acc_all_steps=_pct(arg_ok, mask),
            args_acc_place_steps=_pct(arg_ok, place),
            place_step_acc=_pct(act_ok & cell_ok, place),
        )
    step_ok = act_ok & (arg_ok if enc.domain.continuous else cell_ok | ~place)
    res["step_acc"] = _pct(step_ok, mask)
    res["sequence_exact"] = round(100.0 * float((step_ok | ~mask).all(1).mean()), 3)
    return res


def long_set_config(meta: dict, episodes: int = 1000) -> GenConfig:
    """The §4.2.7 generalization set: maxlen 100, p 0.45, a fixed seed."""
    spec = TaskSpec.of_checkpoint(meta)
    return GenConfig(
        grid=spec.grid,
        continuous=spec.continuous,
        episodes=episodes,
        p=0.45,
        maxlen=100,
        seed=LONG_SEED,
        split=(0.0, 0.0, 1.0),
    )


def evaluate(
    model: PlannerNet,
    meta: dict,
    ds: Dataset | None,
    long_set: bool = True,
    progress: bool = False,
) -> dict:
    """Test-split metrics, plus the long generalization set for swap models (with ``progress``,
    bars on stderr for generating and scoring the long set)."""
    out: dict = {}
    if ds is not None:
        check_compatible(model.cfg, TaskSpec.of_dataset(ds.meta))
        out["test"] = evaluate_batch(model, meta, to_batch(ds, "test"))
    if long_set and TaskSpec.of_checkpoint(meta).is_swap:
        long_ds = generate(long_set_config(meta), progress=progress)
        bar = "long set" if progress else None
        out["long"] = evaluate_batch(model, meta, to_batch(long_ds, "test"), progress=bar)
    return out


def evaluate_run(
    run: Path, data: Path | None = None, long_set: bool = True, progress: bool = False
) -> dict:
    """``neuroplanner evaluate``: the checkpoint at ``run`` on the test split of ``data``
    (default: the dataset it was trained on, found where the run recorded it and checked by its
    fingerprint) and on the long set."""
    from neuroplanner.data.dataset import load
    from neuroplanner.training.checkpoint import load_model, locate

    if not locate(run).exists():  # a bare name is the shipped model
        raise NeuroplannerError(f"no run at {run}")
    model, meta = load_model(run)
    ds = load(data) if data is not None else training_dataset(meta)
    return evaluate(model, meta, ds, long_set=long_set, progress=progress)


def training_dataset(meta: dict) -> Dataset:
    """The dataset a checkpoint was trained on, if it is still where training read it and still
    the same (its fingerprint); otherwise an error that says so and asks for ``--data``."""
    from neuroplanner.data.dataset import is_dataset, load

    data = meta.get("data", {})
    where = data.get("path")
    if where is None:
        raise NeuroplannerError("this run does not record where its dataset is: pass --data DIR")
    if not is_dataset(Path(where)):
        raise NeuroplannerError(
            f"the dataset this run was trained on ({where}) is gone: pass --data DIR"
        )
    ds = load(Path(where))
    if ds.fingerprint != data.get("fingerprint"):
        raise NeuroplannerError(
            f"the dataset at {where} has changed since this run was trained: pass --data DIR"
        )
    return ds
