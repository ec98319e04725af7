"""The stacked LSTM's recurrence in C (``lstm_native.c``), built on first use, loaded by ctypes.

A batched step of the §4.2.5 network is a few thousand multiply-adds per member: through torch
each time step costs a dozen kernel launches and some thirty tensor views, which is where a
batched epoch spent two thirds of its time. One C loop per layer and direction does the same
arithmetic without them, and skips the steps of rows that have already ended.

The library is compiled with the system's C compiler (``$CC``, else ``cc``) for this machine
(``-march=native``) into ``$NEUROPLANNER_CACHE`` (default ``~/.cache/neuroplanner``), under a
name that hashes the source, the flags and the CPU, so that a cache shared by different
machines never loads a library built for another CPU. Without a compiler, or with
``NEUROPLANNER_NATIVE=0``, :func:`available` is false and the caller keeps its torch path.
Nothing here is needed for correctness, only for speed.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import tempfile
from functools import cache
from pathlib import Path

import torch

SOURCE = Path(__file__).with_name("lstm_native.c")
# -fno-trapping-math lets the portable gate loops vectorise (their clamps become selects)
FLAGS: tuple[str, ...] = ("-O3", "-march=native", "-fno-trapping-math", "-fPIC", "-shared")
if platform.machine() in ("x86_64", "AMD64"):
    FLAGS += ("-mprefer-vector-width=512",)
_F = ctypes.POINTER(ctypes.c_float)
_I = ctypes.POINTER(ctypes.c_int32)
_INT = ctypes.c_int


def _cpu() -> str:
    """What the compiled code depends on: the architecture and the CPU's feature flags."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        flags = next((ln for ln in lines if ln.startswith(("flags", "Features"))), "")
    except OSError:
        flags = ""
    return f"{platform.machine()} {flags}"


def _cache_dir() -> Path:
    env = os.environ.get("NEUROPLANNER_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "neuroplanner"


def _build(cc: str, flags: tuple[str, ...], source: Path = SOURCE) -> Path:
    """Compile ``source`` to a shared library in the cache (atomically), or reuse it."""
    src = source.read_bytes()
    key = hashlib.sha256(src + " ".join((cc, *flags, _cpu())).encode()).hexdigest()[:16]
    out_dir = _cache_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = out_dir / f"{source.stem}-{key}.so"
    if lib.exists():
        return lib
    fd, tmp = tempfile.mkstemp(dir=out_dir, suffix=".so.tmp")
    os.close(fd)
    try:
        subprocess.run(
            [cc, *flags, "-o", tmp, str(source), "-lm"],
            check=True,
            capture_output=True,
            timeout=120,
        )
        os.replace(tmp, lib)  # two processes building at once both end with a whole file
    finally:
        Path(tmp).unlink(missing_ok=True)
    return lib


@cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("NEUROPLANNER_NATIVE", "1") == "0":
        return None
    return load(os.environ.get("CC") or "cc", FLAGS)


def load(cc: str, flags: tuple[str, ...]) -> ctypes.CDLL | None:
    """The library built by ``cc`` with ``flags`` (cached), or None where that fails."""
    try:
        lib = ctypes.CDLL(str(_build(cc, flags)))
    except (OSError, subprocess.SubprocessError):
        return None
    lib.np_lstm_forward.argtypes = [_INT] * 4 + [_F, _F, _I, _F, _F, _F, _F]
    lib.np_lstm_backward.argtypes = [_INT] * 4 + [_F, _F, _F, _F, _I, _F, _F, _F]
    lib.np_lstm_forward.restype = lib.np_lstm_backward.restype = None
    return lib


def available() -> bool:
    """True when the C recurrence is built and loaded (not disabled by the environment)."""
    return _library() is not None


def _ptr(t: torch.Tensor, kind: type = _F) -> ctypes._Pointer:
    if not t.is_contiguous():
        raise ValueError("native LSTM: tensors must be contiguous")
    return ctypes.cast(t.data_ptr(), kind)


def lstm_forward(
    zx: torch.Tensor, whh_t: torch.Tensor, lengths: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Gates (activations), cells and outputs (K, T, B, .) of one layer for every member.

    ``zx`` (K, T, B, 4U) is the input projection with both biases, ``whh_t`` (K, U, 4U) the
    transposed recurrent weights, ``lengths`` (K, B) int32 each row's steps; steps past a
    row's length come back as zeros.
    """
    lib = _library()
    assert lib is not None, "native LSTM not available"
    k, n_t, b, g4 = zx.shape
    u = g4 // 4
    _check(zx, whh_t, lengths)
    gates = zx.new_empty(k, n_t, b, g4)
    cells, hs = zx.new_empty(k, n_t, b, u), zx.new_empty(k, n_t, b, u)
    zeros = zx.new_zeros(u)
    lib.np_lstm_forward(
        n_t, k, b, u, _ptr(zx), _ptr(whh_t), _ptr(lengths, _I),
        _ptr(gates), _ptr(cells), _ptr(hs), _ptr(zeros),
    )  # fmt: skip
    return gates, cells, hs


def lstm_backward(
    d_hs: torch.Tensor,
    gates: torch.Tensor,
    cells: torch.Tensor,
    whh: torch.Tensor,
    lengths: torch.Tensor,
) -> torch.Tensor:
    """The gate gradients ``dz`` (K, T, B, 4U) of every step, back through time from ``d_hs``
    (K, T, B, U); ``whh`` (K, 4U, U). Zero past each row's length."""
    lib = _library()
    assert lib is not None, "native LSTM not available"
    k, n_t, b, g4 = gates.shape
    u = g4 // 4
    _check(gates, whh, lengths)
    for t in (d_hs, cells):
        if t.dtype != torch.float32 or tuple(t.shape) != (k, n_t, b, u):
            raise ValueError(f"native LSTM: expected float32 {(k, n_t, b, u)}, got {t.shape}")
    dz = torch.empty_like(gates)
    work, zeros = gates.new_empty(2 * b * u), gates.new_zeros(u)
    lib.np_lstm_backward(
        n_t, k, b, u, _ptr(d_hs), _ptr(gates), _ptr(cells), _ptr(whh),
        _ptr(lengths, _I), _ptr(dz), _ptr(work), _ptr(zeros),
    )  # fmt: skip
    return dz


def _check(z: torch.Tensor, w: torch.Tensor, lengths: torch.Tensor) -> None:
    """Shapes and dtypes the C code trusts: a wrong one would read past a buffer."""
    k, _, b, g4 = z.shape
    u = g4 // 4
    if z.dtype != torch.float32 or w.dtype != torch.float32 or g4 != 4 * u:
        raise ValueError("native LSTM: float32 tensors with 4U gates expected")
    if w.shape[0] != k or w.numel() != k * u * g4:
        raise ValueError(f"native LSTM: weights {tuple(w.shape)} do not fit {k} x {u} units")
    if lengths.dtype != torch.int32 or tuple(lengths.shape) != (k, b):
        raise ValueError(f"native LSTM: lengths must be int32 {(k, b)}, got {lengths.shape}")
