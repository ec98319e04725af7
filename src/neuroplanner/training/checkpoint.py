"""Self-describing checkpoints: safetensors weights with the JSON metadata in the header.

Never a pickle. The header carries the model config, the encoding (what a planner needs to turn
observations into inputs), the dataset fingerprint, the training config, the epoch and metrics.
Loading is strict: the header must have exactly the known keys, its sizes must be sane, its
encoding must be the one its model was built for, and its tensors must have the shapes the
model config gives (checked on the header alone, before any weight is allocated) and hold only
finite values. Saving refuses non-finite weights, so a diverged run never leaves a checkpoint.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import atomic_path, no_such_model
from neuroplanner.networks.config import MAX_LAYERS, MAX_UNITS
from neuroplanner.networks.model import ModelConfig, PlannerNet

FORMAT = "neuroplanner-checkpoint-1"
BEST = "best.safetensors"
HEADER_KEYS = frozenset({"format", "model", "encoding", "train", "data", "n_params", "epoch"})
OPTIONAL_KEYS = frozenset({"metrics", "optimizer_groups", "loop", "history"})
LIMITS = {"n_input": 1 << 20, "layers": MAX_LAYERS, "units": MAX_UNITS, "head": 1 << 16}


def save_checkpoint(path: Path, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    """Write atomically; refuses NaN or infinite values (they would load as a dead planner)."""
    bad = non_finite(tensors)
    if bad:
        raise NeuroplannerError(f"refusing to save {path}: tensor {bad} holds NaN or inf values")
    meta = {"format": FORMAT, **meta}
    with atomic_path(path) as tmp:
        save_file(
            {k: v.contiguous() for k, v in tensors.items()},
            str(tmp),
            metadata={"neuroplanner": json.dumps(meta)},
        )


def non_finite(tensors: dict[str, torch.Tensor]) -> str | None:
    """The name of the first floating-point tensor holding NaN or inf, else None."""
    for k, v in tensors.items():
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            return k
    return None


def shipped(name: str) -> Path:
    """Where the package keeps its shipped model ``name`` (``neuroplanner/models/NAME``)."""
    from importlib.resources import files

    return Path(str(files("neuroplanner") / "models" / name))


def shipped_names() -> str:
    """The shipped models' bare names, for messages (read off the package, never listed by
    hand)."""
    root = shipped("")
    return ", ".join(sorted(p.name for p in root.iterdir() if p.is_dir() and p.name[0] != "_"))


def locate(path: Path | str) -> Path:
    """The one place a model name is resolved: a path that exists is itself; a bare name that
    is no path here (``swap-memory``, ``rearrange``) is the model shipped inside the package,
    so that it loads from a wheel as from the repository."""
    path = Path(path)
    if not path.exists() and len(path.parts) == 1 and shipped(path.name).is_dir():
        return shipped(path.name)
    return path


# --- the one checkpoint format: a safetensors file with a JSON header ---------------------------
HEADER = "neuroplanner"  # the safetensors metadata key that holds the header JSON
FAMILIES = {  # a header's format -> the model family that reads it (online.loader.MODELS)
    FORMAT: "swap",
    "neuroplanner-rearrange-1": "rearrange",  # weights without a header, config.json beside
    "neuroplanner-rearrange-2": "rearrange",
    "neuroplanner-twoarms-1": "two-arms",  # weights without a header, config.json beside
    "neuroplanner-twoarms-2": "two-arms",
}
HEADERLESS = ("neuroplanner-rearrange-1", "neuroplanner-twoarms-1")  # read off config.json
MAX_HEADER = 1 << 20  # bytes of header JSON: a header is a config, not a dataset


def read_header(path: Path) -> dict | None:
    """The JSON header of the safetensors file ``path`` (None where it has none); a file that
    is no safetensors file (a pickle under that name) or a header that is no JSON object is
    refused in one line. Nothing is unpickled and no tensor is read."""
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = (f.metadata() or {}).get(HEADER)
    except (SafetensorError, OSError, ValueError) as e:
        raise NeuroplannerError(f"{path} is not a readable safetensors file: {e}") from None
    if raw is None:
        return None
    if len(raw) > MAX_HEADER:
        raise NeuroplannerError(f"{path}: the checkpoint header is over {MAX_HEADER} bytes")
    try:
        meta = json.loads(raw)
    except (ValueError, RecursionError) as e:
        raise NeuroplannerError(f"{path}: the checkpoint header is not JSON: {e}") from None
    if not isinstance(meta, dict):
        raise NeuroplannerError(f"{path}: the checkpoint header is not a JSON object")
    return meta


def family(path: Path | str) -> str | None:
    """The model family of the checkpoint or model directory ``path`` (a bare name: the
    shipped model), read off its header (``"family"``, else its format); None for anything
    that is no model."""
    path = locate(path)
    if path.is_dir():
        for name in (BEST, "weights.safetensors"):
            if (path / name).is_file():
                found = family(path / name)
                if found is not None:
                    return found
        try:  # a model of a format without a header: its config.json names it
            meta = json.loads((path / "config.json").read_text())
        except (OSError, ValueError, RecursionError):
            return None
        got = meta.get("format") if isinstance(meta, dict) else None
        return FAMILIES.get(got) if got in HEADERLESS else None
    if not path.is_file():
        return None
    meta = read_header(path)
    if meta is None:
        return None
    found = meta.get("family", FAMILIES.get(str(meta.get("format"))))
    return found if isinstance(found, str) else None


def checked_weights(
    path: Path, want: Mapping[str, torch.Tensor], prefix: str = ""
) -> dict[str, torch.Tensor]:
    """The tensors of ``path`` that a model's ``state_dict`` ``want`` (built on the meta
    device: nothing allocated) names, each checked before any use: the file holds exactly
    those names (under ``prefix``), each with the shape the header's config gives (read off
    the file's header, before any weight is loaded), and each finite in the dtype the model
    runs in (a float64 weight of 1e300 is finite in float64 and infinite in float32). Every
    failure is one line."""
    names = {prefix + k: v for k, v in want.items()}
    _check_header_shapes(
        path,
        {k: tuple(v.shape) for k, v in names.items()},
        prefix,
        "is not a readable safetensors file",
    )
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise NeuroplannerError(f"{path} is corrupt: {e}") from None
    out: dict[str, torch.Tensor] = {}
    for k, v in names.items():
        t = tensors[k]
        if t.is_floating_point() != v.is_floating_point() or t.is_complex():
            raise NeuroplannerError(f"{path}: tensor {k} is {t.dtype}, the model needs {v.dtype}")
        run = t.to(v.dtype)
        if run.is_floating_point() and not bool(torch.isfinite(run).all()):
            raise NeuroplannerError(
                f"{path}: tensor {k} holds NaN or inf values in {v.dtype} (the dtype the model "
                "runs in): the run diverged or the file was damaged; retrain it"
            )
        out[k[len(prefix) :]] = run
    return out


def resolve(path: Path | str) -> Path:
    """A run directory means its best checkpoint; a bare name means the shipped model
    (:func:`locate`)."""
    given = Path(path)
    path = locate(path)
    if path.is_dir() and not (path / BEST).exists() and family(path) == "rearrange":
        raise NeuroplannerError(
            f"{given} is a rearrangement model: `neuroplanner rollout {given} --cubes N` runs it "
            "(this verb takes a swap run)"
        )
    if not os.path.lexists(path):
        raise no_such_model(given)
    if path.is_dir():
        path = path / BEST
    if not path.exists():
        raise NeuroplannerError(f"no checkpoint at {path}: train one with `neuroplanner train`")
    return path


def read_meta(path: Path) -> dict:
    """The header, checked: exactly the known keys, a model config that can be built."""
    path = resolve(path)
    meta = read_header(path)
    if meta is None:
        raise NeuroplannerError(f"{path} is not a neuroplanner checkpoint (no metadata)")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise NeuroplannerError(f"{path}: checkpoint format {got!r}, want {FORMAT}")
    missing = sorted(HEADER_KEYS - set(meta))
    extra = sorted(set(meta) - HEADER_KEYS - OPTIONAL_KEYS)
    if missing or extra:
        raise NeuroplannerError(
            f"{path}: the checkpoint header has missing keys {missing} and unknown keys "
            f"{extra}: it was not written by this neuroplanner"
        )
    for key in ("model", "encoding", "train", "data"):
        if not isinstance(meta[key], dict):
            raise NeuroplannerError(
                f"{path}: the checkpoint header's {key!r} is {meta[key]!r}, not a JSON object"
            )
    model_config(path, meta)
    return meta


def model_config(path: Path, meta: dict) -> ModelConfig:
    """The header's model config, with its keys, types and sizes checked."""
    d = meta["model"]
    names = {f.name for f in fields(ModelConfig)}
    if not isinstance(d, dict) or not {"n_input", "heads"} <= set(d) <= names:
        got = sorted(d) if isinstance(d, dict) else d
        raise NeuroplannerError(
            f"{path}: the model config {got} must have n_input, heads and only {sorted(names)}"
        )
    pointer = d.get("pointer", [])
    pair = lambda c: (  # noqa: E731
        isinstance(c, list) and len(c) == 2 and all(type(v) is int and v >= 0 for v in c)
    )
    if not isinstance(pointer, list) or not all(pair(c) for c in pointer):
        raise NeuroplannerError(
            f"{path}: the model's pointer {pointer!r} is not a list of [x, y] input columns"
        )
    try:
        cfg = ModelConfig.from_dict(d)
    except (TypeError, ValueError, KeyError) as e:
        raise NeuroplannerError(f"{path}: the model config is malformed: {e}") from None
    sizes = {"n_input": cfg.n_input, "layers": cfg.layers, "units": cfg.units}
    sizes |= {f"head {h.name}": h.size for h in cfg.heads}
    for name, v in sizes.items():
        limit = LIMITS.get(name, LIMITS["head"])
        if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= limit:
            raise NeuroplannerError(f"{path}: model {name} is {v!r}, must be an integer 1..{limit}")
    width = cfg.n_input * (2 if cfg.memory else 1)
    if any(not (0 <= x < width and 0 <= y < width) for x, y in cfg.pointer):
        raise NeuroplannerError(f"{path}: a pointer cell lies outside the {width}-wide input")
    return cfg


def check_encoding(path: Path, meta: dict, cfg: ModelConfig) -> None:
    """The encoding in the header must be the one the model's input and heads were built for."""
    from neuroplanner.data.spec import TaskSpec

    enc = meta["encoding"]
    if not isinstance(enc, dict) or "kind" not in enc or "grid" not in enc:
        raise NeuroplannerError(f"{path}: the encoding {enc!r} lacks its kind or grid")
    try:
        spec = TaskSpec.of_checkpoint(meta)
        if spec.describe() != enc:
            raise ValueError("it has keys or values this neuroplanner does not make")
        n_input, heads = spec.n_input, spec.heads
    except (TypeError, KeyError, ValueError) as e:
        raise NeuroplannerError(f"{path}: the encoding {enc} is malformed ({e})") from None
    if cfg.n_input != n_input or tuple(cfg.heads) != tuple(heads):
        raise NeuroplannerError(
            f"{path}: the encoding {enc} does not fit the model (input {cfg.n_input}, heads "
            f"{[f'{h.name}:{h.size}' for h in cfg.heads]}; the encoding needs input "
            f"{n_input}, heads {[f'{h.name}:{h.size}' for h in heads]})"
        )


def check_shapes(path: Path, cfg: ModelConfig, prefix: str = "model.") -> None:
    """The file's ``prefix`` tensors against the model config, from the header alone: the model
    is built on the meta device, so nothing is allocated before the sizes agree."""
    path = resolve(path)
    with torch.device("meta"):
        want = {prefix + k: tuple(v.shape) for k, v in PlannerNet(cfg).state_dict().items()}
    _check_header_shapes(path, want, prefix, "is corrupt")


def _check_header_shapes(
    path: Path, want: Mapping[str, tuple[int, ...]], prefix: str, unreadable: str
) -> None:
    """The ``prefix`` tensors named in ``path``'s header are exactly ``want``'s, each of its
    shape; read off the header alone, so nothing is loaded before the sizes agree. A header
    that cannot be read is ``path`` + ``unreadable`` + the reader's reason."""
    try:
        with safe_open(str(path), framework="pt") as f:
            have = {
                k: tuple(f.get_slice(k).get_shape())
                for k in f.keys()  # noqa: SIM118 - safe_open
                if k.startswith(prefix)
            }
    except (SafetensorError, OSError, ValueError) as e:
        raise NeuroplannerError(f"{path} {unreadable}: {e}") from None
    missing, extra = sorted(set(want) - set(have)), sorted(set(have) - set(want))
    if missing or extra:
        raise NeuroplannerError(
            f"{path} does not fit its model config: missing tensors {missing[:3]}, "
            f"unexpected {extra[:3]}"
        )
    for k, shape in want.items():
        if have[k] != shape:
            raise NeuroplannerError(
                f"{path} does not fit its model config: {k} is {list(have[k])}, "
                f"the config gives {list(shape)}"
            )


def load_tensors(path: Path) -> dict[str, torch.Tensor]:
    """All tensors, refused if any holds NaN or inf."""
    try:
        tensors = load_file(str(resolve(path)))
    except (SafetensorError, OSError, ValueError) as e:
        raise NeuroplannerError(f"{path} is corrupt: {e}") from None
    bad = non_finite(tensors)
    if bad:
        raise NeuroplannerError(
            f"{resolve(path)}: tensor {bad} holds NaN or inf values: the run diverged "
            "or the file was damaged; retrain it"
        )
    return tensors


def load_model(path: Path) -> tuple[PlannerNet, dict]:
    """The network and its metadata; a checkpoint of another shape fails with a clear message."""
    meta = read_meta(path)
    cfg = model_config(resolve(path), meta)
    check_encoding(resolve(path), meta, cfg)
    with torch.device("meta"):
        want = PlannerNet(cfg).state_dict()
    tensors = checked_weights(resolve(path), want, prefix="model.")
    model = PlannerNet(cfg)
    model.load_state_dict(tensors, strict=True)
    model.eval()
    return model, meta
