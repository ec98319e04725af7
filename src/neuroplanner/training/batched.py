"""Train K members of one architecture as one batched model, in one process.

Small networks at batch 4 leave the CPU idle between tiny kernels: one run of the §4.2.5 setup
spends most of its time in per-op overhead, not arithmetic. Here K runs that share a shape
(K seeds, or K settings of the loss weights, patience or early-stopping monitor) are stacked:
every parameter gets a leading member axis ``(K, ...)``, every member draws its own batches in
its own order, and one kernel does the work of K. The LSTM's backward pass through time is
written by hand (:class:`_StackedLSTMLayer`) so that a step costs a few dozen kernels whatever
K is; Adam is element-wise, so one Adam over stacked tensors is K Adams.

Each member is the run :func:`neuroplanner.training.train.train` would make alone, to float
tolerance (a test holds it so): the same initial weights (``torch.manual_seed(seed)``), the same
batches (``default_rng([seed, epoch])``), the same validation, early stopping, checkpoints and
files in its own run directory. A member that stops early leaves the stack, so the others run
on without it. Layout inside: member-major, ``(K, T, B, ...)``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from neuroplanner.data.dataset import Dataset
from neuroplanner.data.spec import TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import write_json
from neuroplanner.networks.config import Architecture, ModelConfig
from neuroplanner.networks.model import PlannerNet, n_params
from neuroplanner.training.checkpoint import BEST, save_checkpoint
from neuroplanner.training.config import TrainConfig
from neuroplanner.training.stacked_lstm import _lengths, _StackedLSTMLayer, kmm
from neuroplanner.training.tensors import Batch, primary_metric, to_batch
from neuroplanner.training.train import (
    LAST,
    _loop_state,
    _lr,
    _model_tensors,
    _resume,
    _score,
    _write_history,
)

# What members may differ in: everything else of TrainConfig must be shared (epochs too, unless
# a schedule makes the learning rate depend on them).
PER_MEMBER = ("seed", "patience", "weights", "monitor", "epochs")


def check_batchable(model_cfg: ModelConfig, cfgs: list[TrainConfig]) -> None:
    """Refuse what one stacked model cannot train: other cores, pointers, mixed settings."""
    if model_cfg.core not in ("lstm", "mlp"):
        raise NeuroplannerError(
            f"batched training supports the lstm and mlp cores, not {model_cfg.core!r}: "
            "train it alone"
        )
    if model_cfg.pointer or model_cfg.compare:
        raise NeuroplannerError("batched training does not support pointer heads: train alone")
    if not cfgs:
        raise NeuroplannerError("batched training needs at least one member")
    shared = [{k: v for k, v in asdict(c).items() if k not in PER_MEMBER} for c in cfgs]
    mixed_epochs = len({c.epochs for c in cfgs}) > 1 and cfgs[0].schedule != "constant"
    if any(s != shared[0] for s in shared) or mixed_epochs:
        raise NeuroplannerError(
            f"batched members may differ only in {', '.join(PER_MEMBER)} (epochs only with the "
            "constant schedule): train the others in another batch"
        )
    for c in cfgs:
        c.validate()


def train_batched(
    ds: Dataset,
    outs: list[Path],
    model_cfg: ModelConfig | None,
    cfgs: list[TrainConfig],
    resume: bool = False,
    view: str = "flat",
    log: Callable[[str], None] | None = None,
    stop_after: int | None = None,
) -> list[dict]:
    """Train member ``k`` with ``cfgs[k]`` into ``outs[k]``; returns each member's summary.

    With ``resume``, members that finished are read back, and the others go on from their
    ``last.safetensors`` (members that stopped at different epochs are resumed as groups).
    ``stop_after`` ends every group after that many epochs as if killed (as in ``train()``).
    """
    if len(outs) != len(cfgs) or len({str(Path(o)) for o in outs}) != len(outs):
        raise NeuroplannerError("batched training needs one distinct run directory per member")
    spec = TaskSpec.of_dataset(ds.meta, view)
    model_cfg = model_cfg or ModelConfig.build(spec, Architecture())
    model_cfg = replace(model_cfg, n_input=spec.n_input, heads=spec.heads)
    check_batchable(model_cfg, cfgs)
    outs = [Path(o) for o in outs]
    for o in outs:
        if (o / BEST).exists() and not resume:
            raise NeuroplannerError(
                f"{o} already holds a run: pass --resume or choose another --out"
            )
    torch.set_num_threads(cfgs[0].threads)
    members = [
        _Member.start(ds, o, model_cfg, c, resume, spec) for o, c in zip(outs, cfgs, strict=True)
    ]
    train_b, val_b = to_batch(ds, "train", view), to_batch(ds, "val", view)
    if len(train_b) == 0 or len(val_b) == 0:
        raise NeuroplannerError("the dataset needs at least one train and one validation episode")
    by_epoch: dict[int, list[_Member]] = {}
    for m in members:
        if not m.done:
            by_epoch.setdefault(m.state["epoch"], []).append(m)
    for group in by_epoch.values():
        _Stack(model_cfg, group).fit(train_b, val_b, log, stop_after)
    return [m.finish() for m in members]


class _Member:
    """One run's bookkeeping: its config, directory, loop state and history."""

    def __init__(self, out: Path, cfg: TrainConfig, base_meta: dict, net: PlannerNet) -> None:
        self.out, self.cfg, self.base_meta, self.net = out, cfg, base_meta, net
        self.state: dict = {
            "epoch": 0,
            "best": [-math.inf, -math.inf],
            "best_epoch": 0,
            "stale": 0,
            "history": [],
        }
        self.opt_state: dict[int, dict[str, torch.Tensor]] = {}
        self.done = False
        self.key = primary_metric(net.cfg.heads) if cfg.monitor == "action" else "mean_acc"

    @classmethod
    def start(
        cls, ds: Dataset, out: Path, mc: ModelConfig, cfg: TrainConfig, resume: bool, spec: TaskSpec
    ) -> _Member:
        torch.manual_seed(cfg.seed)  # the same initial weights as a run alone
        net = PlannerNet(mc)
        base_meta = {
            "model": mc.to_dict(),
            "encoding": spec.describe(),
            "train": asdict(cfg),
            "data": {
                "fingerprint": ds.fingerprint,
                "config": ds.meta["config"],
                "task": ds.meta["task"],
            },
            "n_params": n_params(net),
        }
        m = cls(out, cfg, base_meta, net)
        if resume and (out / LAST).exists():
            opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
            m.state = _resume(out, net, opt, mc, cfg, ds)
            m.opt_state = {i: dict(s) for i, s in opt.state_dict()["state"].items()}
        if m.state["epoch"] >= cfg.epochs or m.state["stale"] >= cfg.patience:
            m.done = True
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "config.json", base_meta)
        return m

    def end_epoch(
        self, train_loss: float, seconds: float, tr: dict, va: dict, opt_meta: list
    ) -> None:
        """What train() does after an epoch, given the train and validation metrics: keep the
        best, write last and the history."""
        accs = [v for k, v in va.items() if k.endswith("_acc")]
        va["mean_acc"] = sum(accs) / max(1, len(accs))
        score = _score(va, self.key)
        st = self.state
        st["epoch"] += 1
        rec = {
            "epoch": st["epoch"],
            "seconds": round(seconds, 3),
            "train/loss": train_loss,
            **{f"train/{k}": v for k, v in tr.items()},
            **{f"val/{k}": v for k, v in va.items()},
        }
        st["history"].append(rec)
        meta = {**self.base_meta, "epoch": st["epoch"], "metrics": rec}
        if score > st["best"]:
            st.update(best=score, best_epoch=st["epoch"], stale=0)
            save_checkpoint(self.out / BEST, _model_tensors(self.net), meta)
        else:
            st["stale"] += 1
        opt_t = {f"opt.{i}.{k}": v.clone() for i, s in self.opt_state.items() for k, v in s.items()}
        save_checkpoint(
            self.out / LAST,
            {**_model_tensors(self.net), **opt_t},
            {**meta, "optimizer_groups": opt_meta, "loop": _loop_state(st)},
        )
        _write_history(self.out, st["history"])
        if st["epoch"] >= self.cfg.epochs or st["stale"] >= self.cfg.patience:
            self.done = True

    def finish(self) -> dict:
        path = self.out / "summary.json"
        if self.state["history"] or not path.exists():
            h = self.state["history"]
            best = h[self.state["best_epoch"] - 1] if h else {}
            summary = {"best_epoch": self.state["best_epoch"], "epochs": self.state["epoch"]}
            write_json(path, {**summary, "best": best})
        return json.loads(path.read_text())


class _Stack:
    """The active members' parameters stacked on a leading axis, and one Adam over them."""

    def __init__(self, mc: ModelConfig, members: list[_Member]) -> None:
        self.mc = mc
        self._stack(members)

    def _stack(self, members: list[_Member]) -> None:
        """Stack ``members``' parameters and Adam moments (at the start, and after some stop)."""
        mc = self.mc
        self.members = members
        self.names = [n for n, _ in members[0].net.named_parameters()]
        self.params = {
            n: torch.nn.Parameter(torch.stack([dict(m.net.named_parameters())[n] for m in members]))
            for n in self.names
        }
        # one fused kernel per stacked tensor (element-wise the same Adam as a run alone)
        self.opt = torch.optim.Adam(list(self.params.values()), lr=members[0].cfg.lr, fused=True)
        if members[0].opt_state:  # resumed: stack each member's Adam moments
            sd = self.opt.state_dict()
            sd["state"] = {
                i: {
                    "step": members[0].opt_state[i]["step"].clone(),
                    **{
                        k: torch.stack([m.opt_state[i][k] for m in members])
                        for k in ("exp_avg", "exp_avg_sq")
                    },
                }
                for i in range(len(self.names))
            }
            self.opt.load_state_dict(sd)
        heads = mc.heads
        self.weights = torch.tensor(
            [[dict(m.cfg.weights).get(h.name, 1.0) for h in heads] for m in members]
        )  # (K, H)

    # --- forward ------------------------------------------------------------------------------
    def forward(
        self, x: torch.Tensor, lengths: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """Inputs (K, T, B, F) -> per head (K, T, B, size).

        ``lengths`` (K, B), each row's steps, lets the LSTM skip the steps past them (their
        outputs are zeros there, which the masked losses and metrics never read)."""
        p, mc = self.params, self.mc
        if mc.memory:
            x = torch.cat([x, x[:, :1].expand_as(x)], -1)
        h = x
        if mc.core == "lstm":
            for i in range(mc.layers):
                h = _StackedLSTMLayer.apply(
                    h,
                    p[f"core.weight_ih_l{i}"],
                    p[f"core.weight_hh_l{i}"],
                    p[f"core.bias_ih_l{i}"],
                    p[f"core.bias_hh_l{i}"],
                    lengths,
                )
        else:
            for i in range(mc.layers):
                w, b = p[f"core.{2 * i}.weight"], p[f"core.{2 * i}.bias"]
                h = torch.relu(kmm(h, w) + b[:, None, None])
        k, n_t, n_b, u = h.shape
        flat = h.reshape(k, n_t * n_b, u)  # (K, T*B, U)
        return {
            hd.name: torch.baddbmm(
                p[f"heads.{hd.name}.bias"][:, None],
                flat,
                p[f"heads.{hd.name}.weight"].transpose(1, 2),
            ).view(k, n_t, n_b, -1)
            for hd in mc.heads
        }

    def losses(
        self, out: dict[str, torch.Tensor], tg: dict[str, torch.Tensor], mk: dict[str, torch.Tensor]
    ) -> torch.Tensor:
        """Each member's weighted loss (K,), as ``PlannerNet.loss`` computes it alone."""
        per_head = []
        for hd in self.mc.heads:
            m = mk[hd.name].to(out[hd.name].dtype)  # (K, T, B)
            if hd.kind == "class":
                logp = torch.log_softmax(out[hd.name], -1)
                err = -logp.gather(-1, tg[hd.name][..., None]).squeeze(-1)
            else:
                err = ((out[hd.name] - tg[hd.name].reshape(out[hd.name].shape)) ** 2).mean(-1)
            per_head.append((err * m).sum((1, 2)) / m.sum((1, 2)).clamp(min=1))
        return (torch.stack(per_head, -1) * self.weights).sum(-1)

    @torch.no_grad()
    def metrics(self, data: Batch, chunk: int = 128) -> list[dict[str, float]]:
        """Each member's :func:`head_metrics` over ``data``, all members in one pass.

        Episodes go in order of length, so a chunk runs only as many steps as its longest
        episode (about a third of the padded length on the §4.2.5 data); sums over steps do not
        depend on the order, so the figures are those of ``head_metrics`` to float tolerance.
        Chunks of 128 episodes: on the §4.2.5 data 12 % less CPU than 256 (less padding) and
        than 64 (fewer steps), measured with both splits.
        """
        heads = self.mc.heads
        k = len(self.members)
        lengths = _lengths(data.step_mask)
        order = torch.argsort(lengths, stable=True)
        sums: dict[str, torch.Tensor] = {}
        counts: dict[str, float] = {}
        for lo in range(0, len(order), chunk):
            idx = order[lo : lo + chunk]
            t = int(lengths[idx].max())
            x = data.x[idx, :t].transpose(0, 1)[None].expand(k, -1, -1, -1)  # (K, T, B, F)
            rows = lengths[idx].to(torch.int32)[None].expand(k, -1).contiguous()
            out = self.forward(x, rows)
            for hd in heads:
                m = data.masks[hd.name][idx, :t].transpose(0, 1)[None]  # (1, T, B)
                n = float(m.sum())
                if n == 0:
                    continue
                one = data.targets[hd.name][idx, :t].transpose(0, 1)[None]  # (1, T, B, ...)
                tg = one.expand(k, *one.shape[1:])
                o = out[hd.name]
                if hd.kind == "class":
                    err = -torch.log_softmax(o, -1).gather(-1, tg[..., None]).squeeze(-1)
                    ok = (o.argmax(-1) == tg) & m
                    sums[f"{hd.name}_acc"] = sums.get(f"{hd.name}_acc", 0) + ok.sum((1, 2))
                else:
                    err = ((o - tg.reshape(o.shape)) ** 2).mean(-1)
                sums[f"{hd.name}_loss"] = sums.get(f"{hd.name}_loss", 0) + (err * m).sum((1, 2))
                counts[hd.name] = counts.get(hd.name, 0.0) + n
        keys = sorted(sums, key=lambda key: _metric_order(heads, key))
        return [
            {key: float(sums[key][j]) / counts[key.rsplit("_", 1)[0]] for key in keys}
            for j in range(k)
        ]

    # --- the loop ----------------------------------------------------------------------------
    def fit(
        self,
        train_b: Batch,
        val_b: Batch,
        log: Callable[[str], None] | None,
        stop_after: int | None = None,
    ) -> None:
        cfg = self.members[0].cfg
        epochs_run = 0
        while self.members and (stop_after is None or epochs_run < stop_after):
            epochs_run += 1
            epoch = self.members[0].state["epoch"]
            t0 = time.perf_counter()
            losses = self._epoch(train_b, cfg, epoch)
            seconds = (time.perf_counter() - t0) / len(self.members)  # each member's share
            groups = self.opt.state_dict()["param_groups"]
            trs, vas = self.metrics(train_b), self.metrics(val_b)
            for k, m in enumerate(self.members):
                self._unstack(k, m)
                m.end_epoch(losses[k], seconds, trs[k], vas[k], groups)
            if log is not None:
                log(f"epoch {epoch + 1}: {len(self.members)} members")
            keep = [k for k, m in enumerate(self.members) if not m.done]
            if len(keep) < len(self.members):
                self._keep(keep)

    def _epoch(self, data: Batch, cfg: TrainConfig, epoch: int) -> list[float]:
        for group in self.opt.param_groups:
            group["lr"] = _lr(cfg, epoch)
        orders = np.stack(
            [
                np.random.default_rng([m.cfg.seed, epoch]).permutation(len(data))
                for m in self.members
            ]
        )  # (K, N)
        steps = _lengths(data.step_mask)
        totals = torch.zeros(len(self.members), dtype=torch.float64)
        for lo in range(0, orders.shape[1], cfg.batch_size):
            idx = torch.from_numpy(orders[:, lo : lo + cfg.batch_size])  # (K, B)
            t = int(steps[idx].max())  # the longest episode among every member's batch
            x = data.x[idx][:, :, :t].transpose(1, 2)  # (K, T, B, F)
            tg = {k: v[idx][:, :, :t].transpose(1, 2) for k, v in data.targets.items()}  # (K,T,B)
            mk = {k: v[idx][:, :, :t].transpose(1, 2) for k, v in data.masks.items()}
            rows = steps[idx].to(torch.int32)  # (K, B)
            loss = self.losses(self.forward(x.contiguous(), rows), tg, mk)
            self.opt.zero_grad(set_to_none=True)
            loss.sum().backward()  # members share no parameters: each gets its own gradient
            self.opt.step()
            totals += loss.detach().double() * idx.shape[1]
        return (totals / orders.shape[1]).tolist()

    def _unstack(self, k: int, m: _Member) -> None:
        """Copy member ``k``'s weights and Adam moments out of the stack."""
        with torch.no_grad():
            for n, p in m.net.named_parameters():
                p.copy_(self.params[n][k])
        st = self.opt.state
        m.opt_state = {
            i: {
                "step": st[p]["step"].clone(),
                "exp_avg": st[p]["exp_avg"][k].clone(),
                "exp_avg_sq": st[p]["exp_avg_sq"][k].clone(),
            }
            for i, p in enumerate(self.params.values())
        }

    def _keep(self, keep: list[int]) -> None:
        """Drop the members that stopped: the rest go on in a smaller stack, moments kept."""
        members = [self.members[k] for k in keep]
        if not members:
            self.members = []
            return
        self._stack(members)


def _metric_order(heads: tuple, key: str) -> tuple[int, int]:
    """head_metrics' key order: per head, the loss then the accuracy."""
    name, what = key.rsplit("_", 1)
    return [h.name for h in heads].index(name), 0 if what == "loss" else 1
