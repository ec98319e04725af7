"""The stacked LSTM's kernels: K members' LSTM layers as one autograd function whose backward
pass through time is written by hand (:class:`_StackedLSTMLayer`), so that a step costs a few
dozen kernels whatever K is (the C recurrence of :mod:`neuroplanner.training.native` where it
builds). Held to K runs alone by ``tests/test_batched.py``."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import torch

from neuroplanner.training import native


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
