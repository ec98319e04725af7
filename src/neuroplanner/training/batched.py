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
import warnings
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
from neuroplanner.training import native
from neuroplanner.training.checkpoint import BEST, save_checkpoint
from neuroplanner.training.config import TrainConfig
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


def _lengths(step_mask: torch.Tensor) -> torch.Tensor:
    """Each episode's steps up to its last real one (N,): the steps the LSTM must run."""
    t = torch.arange(1, step_mask.shape[1] + 1)
    return (step_mask * t).amax(1) if step_mask.shape[1] else step_mask.sum(1)


def kmm(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Each member's ``x @ w.T``: (K, T, B, F) and (K, O, F) -> (K, T, B, O), one bmm."""
    k, n_t, b, n_f = x.shape
    return torch.bmm(x.reshape(k, n_t * b, n_f), w.transpose(1, 2)).view(k, n_t, b, -1)


def _forward_steps(
    zx: torch.Tensor,
    w_hh_t: torch.Tensor,
    gates: torch.Tensor,
    cells: torch.Tensor,
    hs: torch.Tensor,
) -> None:
    """The recurrence, (T, K, B, .) in place: gates, cells and outputs of every step."""
    u = w_hh_t.shape[1]
    h = torch.zeros_like(hs[0])
    c = torch.zeros_like(cells[0])
    for t in range(zx.shape[0]):
        z = torch.baddbmm(zx[t], h, w_hh_t)
        a = gates[t]
        torch.sigmoid(z, out=a)
        g = a[:, :, 2 * u : 3 * u]
        torch.tanh(z[:, :, 2 * u : 3 * u], out=g)
        c = torch.addcmul(a[:, :, u : 2 * u] * c, a[:, :, :u], g, out=cells[t])
        h = torch.mul(a[:, :, 3 * u :], torch.tanh(c), out=hs[t])


def _backward_steps(
    d_hs: torch.Tensor,
    o_dtc: torch.Tensor,
    coef: torch.Tensor,
    f: torch.Tensor,
    w_hh: torch.Tensor,
    dz: torch.Tensor,
) -> None:
    """Back through time: the gate gradients ``dz`` (T, K, B, 4U) of every step, in place."""
    n_t = d_hs.shape[0]
    dh = d_hs[n_t - 1]
    dc = dh * o_dtc[n_t - 1]
    for s in range(n_t):
        t = n_t - 1 - s
        if s > 0:
            dh = d_hs[t] + dh
            dc = torch.addcmul(dc, dh, o_dtc[t])
        torch.mul(torch.cat([dc, dc, dc, dh], -1), coef[t], out=dz[t])
        dh = torch.bmm(dz[t], w_hh)  # to the step before
        dc = dc * f[t]


def _compiled(fn: Callable) -> Callable:
    """``fn`` under TorchScript, which runs these step loops without the interpreter between
    kernels (same kernels, same results); plain ``fn`` where TorchScript is missing or refuses
    it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter(
                "ignore", DeprecationWarning
            )  # deprecated in torch 2.13, still works
            return torch.jit.script(fn)
    except Exception:
        return fn


_forward_steps_c = _compiled(_forward_steps)
_backward_steps_c = _compiled(_backward_steps)


class _StackedLSTMLayer(torch.autograd.Function):
    """One LSTM layer for K members at once, ``nn.LSTM``'s weights and gate order (i, f, g, o).

    Python pays per kernel launch, not per member: forward and backward through time are
    written out (the step loops compiled by TorchScript) so that a time step costs a handful of
    kernels for all members together, and everything that does not carry across time (input
    projections, gate derivatives, weight gradients) runs once over all steps.
    """

    @staticmethod
    def forward(
        ctx,
        x: torch.Tensor,  # (K, T, B, F)
        w_ih: torch.Tensor,  # (K, 4U, F)
        w_hh: torch.Tensor,  # (K, 4U, U)
        b_ih: torch.Tensor,  # (K, 4U)
        b_hh: torch.Tensor,  # (K, 4U)
        lengths: torch.Tensor | None = None,  # (K, B) int32: each row's steps, for the C path
    ) -> torch.Tensor:
        k, n_t, b, n_f = x.shape
        zx = torch.baddbmm(
            (b_ih + b_hh)[:, None], x.reshape(k, n_t * b, n_f), w_ih.transpose(1, 2)
        ).view(k, n_t, b, -1)  # (K, T, B, 4U)
        # contiguous: a bmm against the transposed view is the slow path (7 % of an epoch)
        w_hh_t = w_hh.transpose(1, 2).contiguous()
        ctx.native = lengths is not None and native.available() and x.dtype == torch.float32
        if ctx.native and lengths is not None:
            gates, cells, hs = native.lstm_forward(zx, w_hh_t, lengths)
        else:
            gates, cells, hs = _recurrence(zx, w_hh_t)
        ctx.lengths = lengths
        ctx.save_for_backward(x, w_ih, w_hh, gates, cells, hs)
        return hs

    @staticmethod
    def backward(ctx, d_hs: torch.Tensor):
        x, w_ih, w_hh, gates, cells, hs = ctx.saved_tensors
        k, n_t, b, u4 = gates.shape
        u = u4 // 4
        if ctx.native:
            dz = native.lstm_backward(d_hs.contiguous(), gates, cells, w_hh, ctx.lengths)
        else:
            dz = _gate_gradients(d_hs, gates, cells, w_hh)
        h_prev = torch.cat([hs.new_zeros(k, 1, b, u), hs[:, :-1]], 1)
        dz_f = dz.view(k, n_t * b, u4)  # (K, T*B, 4U)
        d_b = dz_f.sum(1)
        d_w_ih = torch.bmm(dz_f.transpose(1, 2), x.reshape(k, n_t * b, -1))
        d_w_hh = torch.bmm(dz_f.transpose(1, 2), h_prev.view(k, n_t * b, u))
        d_x = None
        if ctx.needs_input_grad[0]:
            d_x = torch.bmm(dz_f, w_ih).view(k, n_t, b, -1)
        return d_x, d_w_ih, d_w_hh, d_b, d_b, None


def _recurrence(
    zx: torch.Tensor, w_hh_t: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The torch path of the forward recurrence, member-major in and out (time-major inside,
    where a step is one slice)."""
    k, n_t, b, u4 = zx.shape
    u = u4 // 4
    gates, cells, hs = (
        zx.new_empty(n_t, k, b, u4),
        zx.new_empty(n_t, k, b, u),
        zx.new_empty(n_t, k, b, u),
    )
    _forward_steps_c(zx.transpose(0, 1).contiguous(), w_hh_t, gates, cells, hs)
    return tuple(t.transpose(0, 1).contiguous() for t in (gates, cells, hs))  # type: ignore[return-value]


def _gate_gradients(
    d_hs: torch.Tensor, gates: torch.Tensor, cells: torch.Tensor, w_hh: torch.Tensor
) -> torch.Tensor:
    """The torch path of the backward recurrence: ``dz`` (K, T, B, 4U) from ``d_hs``
    (time-major inside)."""
    d_hs, gates, cells = (t.transpose(0, 1).contiguous() for t in (d_hs, gates, cells))
    _, k, b, u4 = gates.shape
    u = u4 // 4
    i, f, g, o = gates.split(u, -1)
    tc = torch.tanh(cells)
    c_prev = torch.cat([cells.new_zeros(1, k, b, u), cells[:-1]])
    slope = torch.addcmul(gates, gates, gates, value=-1)  # sigmoid' = a - a^2 on i, f, o
    slope[..., 2 * u : 3 * u].add_(1).sub_(g)  # tanh' = 1 - g^2 on g
    # dz = [dc*g, dc*c_prev, dc*i, dh*tc] * slope: all but dc and dh is known before the loop
    coef = torch.cat([g, c_prev, i, tc], -1) * slope
    o_dtc = torch.addcmul(o, o * tc, tc, value=-1)  # o * tanh'(c)
    dz = torch.empty_like(gates)
    _backward_steps_c(d_hs, o_dtc, coef, f, w_hh, dz)
    return dz.transpose(0, 1).contiguous()
