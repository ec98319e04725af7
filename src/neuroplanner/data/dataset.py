"""Generate, save and load datasets: a directory of ``meta.json`` plus one ``.npy`` per array.

Swap episodes come from :func:`neuroplanner.data.simulate.simulate_swap`, a vectorised copy of
the scalar expert and failure model (a test replays every episode through them); the limit cases
come from the scalar expert itself. Episodes are split by episode (train | val | test, in that
order on disk).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from neuroplanner.data.simulate import padded, simulate_swap
from neuroplanner.data.spec import TASKS, TaskSpec
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import (
    TMP_TAG,
    check_out_dir,
    check_regular,
    fsync_dir,
    fsync_file,
    output_lock,
    read_json,
    real_path,
    tmp_name,
)
from neuroplanner.limits import MAX_BYTES
from neuroplanner.world.domain import Domain, FailureModel, random_swap_task, swap_task
from neuroplanner.world.encoding import Encoding
from neuroplanner.world.expert import Episode, run_expert

FORMAT_VERSION = 2  # 2: meta.json carries a checksum of itself ("meta_sha256")
SWAP_ARRAYS = ("obs", "action", "args", "mask", "failed", "move", "length")
OVERLONG = ("resample", "truncate")
PLAN_STEPS = 7  # six primitives and Done
RESAMPLE_DRAWS = 20  # resample gives up after this many draws per wanted episode (+ 10,000)
ECHO_ARRAYS = ("inputs", "target", "mask")
META_KEYS = frozenset(
    {
        "format_version",
        "task",
        "config",
        "seed",
        "vocabulary",
        "episodes",
        "arrays",
        "splits",
        "counts",
        "sha256",
        "meta_sha256",
    }
)


@dataclass(frozen=True)
class GenConfig:
    """Everything that decides a dataset's bytes."""

    task: str = field(default="swap", metadata={"choices": TASKS})
    """swap, or one of the App. A.1 echo tasks: echo, echo-single, echo-discrete, echo-variable"""
    continuous: bool = False
    """continuous domain [0,1]^2 instead of the grid"""
    grid: int = 10
    """grid side G (3..64); in the continuous domain it sets the cell width 1/G"""
    episodes: int = 3000
    """episodes before augmentation (thesis: 3000)"""
    p: float = 0.2
    """per-primitive failure probability in [0, 1) (thesis: 0.2; 0.45 for the long test)"""
    maxlen: int = 30
    """padded sequence length (thesis: 30; 100 for the long test)"""
    seed: int = 0
    """seed of every random draw"""
    split: tuple[float, float, float] = field(default=(0.6, 0.2, 0.2), metadata={"sep": "/"})
    """train / validation / test fractions, by episode"""
    augment: float = 0.0
    """fraction of limit-case episodes added to the training split (thesis §4.2.6: up to 0.05)"""
    limit_cases: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    """which plan primitives (0..5) the limit cases make fail"""
    overlong: str = field(default="resample", metadata={"choices": OVERLONG})
    """episodes longer than maxlen: resample (drop and draw another) or truncate (keep, no Done)"""
    delay: int = 3
    """echo tasks: output delay in steps"""

    def validate(self) -> None:
        if self.task not in TASKS:
            raise NeuroplannerError(f"unknown task {self.task!r}: use one of {list(TASKS)}")
        Domain(self.grid, self.continuous)  # checks the grid range
        FailureModel(self.p)  # checks p
        if self.episodes < 1:
            raise NeuroplannerError("episodes must be at least 1")
        if self.task == "swap" and self.maxlen < PLAN_STEPS:
            raise NeuroplannerError(
                f"maxlen {self.maxlen} is too short for the {PLAN_STEPS}-step plan: use >= 7"
            )
        if self.task != "swap" and not 1 <= self.delay < self.maxlen:
            raise NeuroplannerError(f"delay must be in 1..maxlen-1, got {self.delay}")
        if (
            len(self.split) != 3
            or not all(math.isfinite(f) and f >= 0 for f in self.split)
            or abs(sum(self.split) - 1) > 1e-6
        ):
            raise NeuroplannerError(f"split {self.split} must be three fractions summing to 1")
        if not 0.0 <= self.augment <= 1.0:
            raise NeuroplannerError(f"augment {self.augment} must be a fraction in [0, 1]")
        if any(not 0 <= j <= 5 for j in self.limit_cases) or not self.limit_cases:
            raise NeuroplannerError("limit cases name plan primitives 0..5")
        if self.overlong not in OVERLONG:
            raise NeuroplannerError(f"overlong must be one of {list(OVERLONG)}")
        if not 0 <= self.seed < 2**63:
            raise NeuroplannerError(f"seed must be an integer in 0..2**63-1, got {self.seed}")
        need = self.episodes * (1 + self.augment) * self.maxlen * self._bytes_per_step
        if need > MAX_BYTES:
            raise NeuroplannerError(
                f"{self.episodes} episodes of maxlen {self.maxlen} need about "
                f"{need / 2**30:.1f} GiB of arrays (at most {MAX_BYTES >> 30} GiB): "
                "ask for fewer episodes or a shorter maxlen"
            )

    @property
    def _bytes_per_step(self) -> int:
        if self.task == "swap":
            return 4 * 7 + 4 * 2 + 4  # obs, args, action/mask/failed/move
        if self.task in ("echo-discrete", "echo-variable"):
            return 4 * (self.grid + 1) + 8 + 1
        return 4 + 8 + 1

    @classmethod
    def from_dict(cls, d: dict) -> GenConfig:
        """Inverse of ``asdict`` (JSON turns tuples into lists); other keys are refused."""
        if not isinstance(d, dict):
            raise NeuroplannerError(f"a dataset config must be a JSON object, got {d!r}")
        names = {f.name for f in fields(cls)}
        if set(d) != names:
            missing, extra = sorted(names - set(d)), sorted(set(d) - names)
            raise NeuroplannerError(
                f"dataset config keys do not match this neuroplanner: missing {missing}, "
                f"unknown {extra}"
            )
        try:
            return cls(**{**d, "split": tuple(d["split"]), "limit_cases": tuple(d["limit_cases"])})
        except TypeError as e:
            raise NeuroplannerError(f"dataset config is malformed: {e}") from None

    @property
    def spec(self) -> TaskSpec:
        """The task these episodes are for (see :mod:`neuroplanner.data.spec`)."""
        return TaskSpec(task=self.task, grid=self.grid, continuous=self.continuous)

    @property
    def domain(self) -> Domain:
        return self.spec.domain

    @property
    def encoding(self) -> Encoding:
        return self.spec.encoding


@dataclass
class Dataset:
    """Arrays by name, plus the metadata that describes them."""

    arrays: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    path: Path | None = None
    """where it was loaded from (None: generated in memory); a run records it"""

    @property
    def config(self) -> GenConfig:
        return GenConfig.from_dict(self.meta["config"])

    @property
    def spec(self) -> TaskSpec:
        """The task of these episodes, rebuilt from the metadata (:meth:`TaskSpec.of_dataset`)."""
        return TaskSpec.of_dataset(self.meta)

    def split(self, name: str) -> dict[str, np.ndarray]:
        """The arrays of one split: ``train``, ``val`` or ``test``."""
        bounds = self.meta["splits"]
        if name not in bounds:
            raise NeuroplannerError(f"unknown split {name!r}: use one of {list(bounds)}")
        lo, hi = bounds[name]
        return {k: v[lo:hi] for k, v in self.arrays.items()}

    @property
    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.meta["sha256"], sort_keys=True).encode()).hexdigest()


def episodes_to_arrays(episodes: list[Episode], enc: Encoding, maxlen: int) -> dict:
    """Scalar :class:`Episode` objects -> the same padded arrays as :func:`simulate_swap`."""
    n = len(episodes)
    out = padded(n, maxlen, enc)
    for i, ep in enumerate(episodes):
        for t, (s, a) in enumerate(zip(ep.states[:maxlen], ep.actions[:maxlen], strict=True)):
            out["obs"][i, t] = enc.compact_obs(s, ep.task.temp if t == 0 else None)
            out["action"][i, t] = enc.action_class(a)
            out["args"][i, t] = enc.compact_args(a)
            out["mask"][i, t] = True
            out["failed"][i, t] = ep.failed[t]
            out["move"][i, t] = ep.moves[t]
    out["length"] = out["mask"].sum(1).astype(np.int16)
    return out


def limit_case_episodes(cfg: GenConfig, count: int, rng: np.random.Generator) -> list[Episode]:
    """First-level limit cases (§4.2.6): one plan primitive fails until the episode fills maxlen."""
    dom = cfg.domain
    eps = []
    for i in range(count):
        j = cfg.limit_cases[i % len(cfg.limit_cases)]
        n_fail = cfg.maxlen - PLAN_STEPS if j % 2 == 0 else (cfg.maxlen - PLAN_STEPS) // 2
        task = random_swap_task(dom, rng)
        fm = FailureModel(0.0, rule=f"limit-{j}", k=n_fail)
        eps.append(run_expert(dom, task, fm, rng, max_steps=cfg.maxlen))
    return eps


def _generate_swap(cfg: GenConfig, rng: np.random.Generator, progress: bool) -> tuple[dict, dict]:
    chunks: list[dict] = []
    have = dropped = drawn = 0
    limit = RESAMPLE_DRAWS * cfg.episodes + 10_000
    bar = tqdm(total=cfg.episodes, desc="episodes", disable=not progress, unit="ep")
    while have < cfg.episodes:
        if drawn >= limit:
            bar.close()
            raise NeuroplannerError(_overlong_message(cfg, have, drawn))
        need = cfg.episodes - have
        n_draw = min(max(64, int(need * 1.15) + 16), limit - drawn + 64)
        sim = simulate_swap(cfg.domain, n_draw, cfg.p, cfg.maxlen, rng)
        drawn += n_draw
        keep = sim.pop("finished")
        if cfg.overlong == "truncate":
            keep[:] = True
        dropped += int((~keep).sum())
        idx = np.flatnonzero(keep)[:need]
        chunks.append({k: v[idx] for k, v in sim.items()})
        have += len(idx)
        bar.update(len(idx))
    bar.close()
    arrays = {k: np.concatenate([c[k] for c in chunks]) for k in SWAP_ARRAYS}
    n_train, n_val, _ = _split_counts(cfg.episodes, cfg.split)
    n_aug = round(cfg.augment * cfg.episodes)
    if n_aug:
        lim = episodes_to_arrays(limit_case_episodes(cfg, n_aug, rng), cfg.encoding, cfg.maxlen)
        order = rng.permutation(n_train + n_aug)
        arrays = {
            k: np.concatenate([np.concatenate([v[:n_train], lim[k]])[order], v[n_train:]])
            for k, v in arrays.items()
        }
        n_train += n_aug
    stats = {"dropped_overlong": dropped, "limit_cases": n_aug}
    return arrays, {"splits": _bounds(n_train, n_val, len(arrays["mask"])), "counts": stats}


def expected_length(p: float) -> float:
    """Mean expert episode length at failure probability ``p``: three moves, then Done. A move
    is rounds of picks until one succeeds (1 / (1 - p) tries) and one place; a failed place
    drops the cube, so a move takes 1 / (1 - p) rounds (9.44 steps at p 0.2, 27.25 at 0.6)."""
    tries = 1.0 / (1.0 - p)
    return 3 * tries * (tries + 1) + 1


def _overlong_message(cfg: GenConfig, have: int, drawn: int) -> str:
    return (
        f"gave up resampling: only {have} of {drawn} episodes drawn at p {cfg.p} ended within "
        f"maxlen {cfg.maxlen} (the expected episode length is "
        f"{expected_length(cfg.p):.1f} steps): raise --maxlen, lower --p, "
        "or keep cut episodes with --overlong truncate"
    )


def _split_counts(n: int, split: tuple[float, float, float]) -> tuple[int, int, int]:
    n_train = int(round(n * split[0]))
    n_val = int(round(n * split[1]))
    return n_train, n_val, n - n_train - n_val


def _bounds(n_train: int, n_val: int, n: int) -> dict[str, list[int]]:
    return {
        "train": [0, n_train],
        "val": [n_train, n_train + n_val],
        "test": [n_train + n_val, n],
    }


# --- App. A.1 echo tasks ---------------------------------------------------------------
def _generate_echo(cfg: GenConfig, rng: np.random.Generator) -> tuple[dict, dict]:
    n, t_len, d = cfg.episodes, cfg.maxlen, cfg.delay
    k = cfg.grid  # number of discrete values
    mask = np.zeros((n, t_len), dtype=bool)
    if cfg.task == "echo":  # a fresh real each step, echoed d steps later
        x = rng.random((n, t_len), dtype=np.float32)
        inputs, target = x[..., None], np.roll(x, d, axis=1)
        mask[:, d:] = True
    elif cfg.task == "echo-single":  # one real at t = 0, to be repeated from t = d on
        v = rng.random(n, dtype=np.float32)
        inputs = np.zeros((n, t_len, 1), np.float32)
        inputs[:, 0, 0] = v
        target = np.repeat(v[:, None], t_len, 1)
        mask[:, d:] = True
    elif cfg.task == "echo-discrete":  # a class each step, echoed d steps later
        c = rng.integers(0, k, (n, t_len))
        inputs = np.eye(k, dtype=np.float32)[c]
        target = np.roll(c, d, axis=1).astype(np.int64)
        mask[:, d:] = True
    else:  # echo-variable: a class at t = 0, to be emitted when the trigger bit comes
        c = rng.integers(0, k, n)
        trig = rng.integers(1, t_len, n)
        inputs = np.zeros((n, t_len, k + 1), np.float32)
        inputs[np.arange(n), 0, c] = 1.0
        inputs[np.arange(n), trig, k] = 1.0
        target = np.full((n, t_len), k, dtype=np.int64)  # class k = "nothing to say"
        target[np.arange(n), trig] = c
        mask[:] = True
    n_train, n_val, _ = _split_counts(n, cfg.split)
    arrays = {"inputs": inputs.astype(np.float32), "target": target, "mask": mask}
    return arrays, {"splits": _bounds(n_train, n_val, n), "counts": {}}


def generate(cfg: GenConfig, progress: bool = False) -> Dataset:
    """Make the dataset ``cfg`` describes; the same config always gives the same bytes."""
    cfg.validate()
    rng = np.random.default_rng(cfg.seed)
    if cfg.task == "swap":
        arrays, info = _generate_swap(cfg, rng, progress)
        vocab = cfg.encoding.vocabulary
    else:
        arrays, info = _generate_echo(cfg, rng)
        vocab = []
    meta = {
        "format_version": FORMAT_VERSION,
        "task": cfg.task,
        "config": asdict(cfg),
        "seed": cfg.seed,
        "vocabulary": vocab,
        "episodes": int(len(arrays["mask"])),
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape)} for k, v in arrays.items()},
        **info,
    }
    meta["sha256"] = {k: hashlib.sha256(v.tobytes()).hexdigest() for k, v in arrays.items()}
    meta = json.loads(json.dumps(meta))  # exactly what meta.json will hold (tuples -> lists)
    meta["meta_sha256"] = meta_checksum(meta)
    return Dataset(arrays, meta)


def meta_checksum(meta: dict) -> str:
    """SHA-256 of the metadata itself (all but this checksum), so an edit of meta.json (the
    config, the splits, the array checksums) is caught on load, not trained on."""
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


# --- storage ------------------------------------------------------------------------------------
_ARRAY_NAME = re.compile(r"^[a-z_]{1,32}$")


def is_dataset(path: Path) -> bool:
    return (Path(path) / "meta.json").exists()


def format_version(path: Path) -> int | None:
    """The format version of the dataset at ``path``, or None if it is not one."""
    try:
        meta = read_json(Path(path) / "meta.json", "dataset")
    except NeuroplannerError:
        return None
    return meta.get("format_version") if isinstance(meta, dict) else None


def _dataset_files(path: Path) -> set[str] | None:
    """The file names a dataset of this program holds, read off its meta.json; None when
    ``path`` holds no meta.json this program could have written."""
    try:
        meta = read_json(path / "meta.json", "dataset")
    except NeuroplannerError:
        return None
    if not (
        isinstance(meta, dict)
        and isinstance(meta.get("format_version"), int)
        and isinstance(meta.get("arrays"), dict)
        and isinstance(meta.get("sha256"), dict)
        and all(isinstance(k, str) and _ARRAY_NAME.match(k) for k in meta["arrays"])
    ):
        return None
    return {"meta.json", *(f"{k}.npy" for k in meta["arrays"])}


def _only_dataset_parts(path: Path) -> bool:
    """A directory holding nothing but plain ``*.npy`` files and ``meta.json`` (a dataset, or a
    dataset this program was writing or removing when it was killed)."""
    return all(
        (e.name == "meta.json" or (e.name.endswith(".npy") and _ARRAY_NAME.match(e.name[:-4])))
        and e.is_file()
        and not e.is_symlink()
        for e in path.iterdir()
    )


def check_replaceable(out: Path, overwrite: bool) -> None:
    """Refuse to write ``out`` unless it is new, empty, or (with ``overwrite``) a dataset of
    this program holding nothing else: a user's own files are never replaced."""
    out = Path(out)
    if not out.exists():
        return
    if not out.is_dir():
        raise NeuroplannerError(f"{out} is a file, not a dataset directory: choose another --out")
    entries = sorted(os.listdir(out))
    if entries:
        _check_dataset_only(out, entries, overwrite)
    real = real_path(out)
    old = real.with_name(f".{real.name}.old")
    if os.path.lexists(old):  # recover() has put back or removed its own: this one is not
        raise NeuroplannerError(
            f"{old.name} beside {out} is in the way (replacing {out} moves the old dataset "
            "there) and was not left by this program: move it away or choose another --out"
        )


def _check_dataset_only(out: Path, entries: list[str], overwrite: bool) -> None:
    ours = _dataset_files(out)
    if ours is None:
        raise NeuroplannerError(
            f"{out} holds files that are not a neuroplanner dataset (e.g. {entries[0]}): "
            "choose another --out (--overwrite replaces only a dataset)"
        )
    foreign = [e for e in entries if e not in ours]
    if foreign:
        raise NeuroplannerError(
            f"{out} is a dataset but also holds other files ({', '.join(foreign[:3])}): "
            "move them out or choose another --out; they are never removed"
        )
    if not overwrite:
        raise NeuroplannerError(f"{out} already holds a dataset: pass --overwrite to replace it")


def recover(out: Path) -> list[str]:
    """Finish or undo a save into ``out`` that was killed (call it under ``out``'s lock).

    A kill between the two renames leaves ``.NAME.old`` and no ``NAME``: the old dataset is put
    back. A ``.NAME.old`` beside a complete ``NAME`` and this program's temp directories
    (``.NAME.np-tmp-*`` holding only dataset parts) are removed. Anything else is left alone.
    Returns what it did, one line each.
    """
    out = Path(out)
    parent = out.parent
    done: list[str] = []
    if not parent.is_dir():
        return done
    old = parent / f".{out.name}.old"
    if old.is_dir() and not old.is_symlink() and _only_dataset_parts(old):
        if not out.exists():
            os.replace(old, out)
            done.append(f"restored {out} from {old.name} (a save was killed)")
        elif out.is_dir() and _dataset_files(out) is not None:
            _discard(old, out.name)
            done.append(f"removed {old.name} (left by a killed save)")
        fsync_dir(parent)
    for entry in sorted(os.listdir(parent)):
        p = parent / entry
        if (
            entry.startswith(f".{out.name}{TMP_TAG}")
            and p.is_dir()
            and not p.is_symlink()
            and _only_dataset_parts(p)
        ):
            shutil.rmtree(p)
            done.append(f"removed {entry} (left by a killed save)")
    return done


def _discard(path: Path, name: str) -> None:
    """Remove a directory of dataset parts: renamed to a temp name of output ``name`` first, so
    a kill halfway leaves a directory that :func:`recover` recognises as temporary."""
    trash = path.with_name(tmp_name(name))
    os.replace(path, trash)
    shutil.rmtree(trash)


def generate_to(
    cfg: GenConfig, out: Path, *, overwrite: bool = False, progress: bool = False
) -> Dataset:
    """Generate ``cfg``'s dataset and save it at ``out``, holding ``out``'s lock throughout; an
    ``out`` that cannot be replaced is refused before any episode is simulated."""
    out = check_out_dir(out)
    cfg.validate()
    with output_lock(out, "--out"):
        out = real_path(out)  # a symlinked --out: the dataset it points to is replaced
        recover(out)
        check_replaceable(out, overwrite)
        ds = generate(cfg, progress=progress)
        save(ds, out, overwrite=overwrite)
    return ds


def save(ds: Dataset, out: Path, overwrite: bool = False) -> None:
    """Write atomically: a temp directory beside ``out``, fsynced, renamed into place.

    Holds ``out``'s lock, recovers from a killed earlier save, and replaces only a dataset.
    """
    with output_lock(out, "--out"):
        out = real_path(out)  # a symlinked --out: the dataset it points to is replaced
        recover(out)
        check_replaceable(out, overwrite)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(tmp_name(out.name))
        tmp.mkdir()
        try:
            _write_parts(ds, tmp)
            if out.exists():
                old = out.with_name(f".{out.name}.old")
                os.replace(out, old)
                fsync_dir(out.parent)
                os.replace(tmp, out)
                fsync_dir(out.parent)
                _discard(old, out.name)
            else:
                os.replace(tmp, out)
            fsync_dir(out.parent)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)


def _write_parts(ds: Dataset, tmp: Path) -> None:
    """Every array and ``meta.json`` into the temp directory ``tmp``, fsynced; a full disk is
    one line naming the dataset (numpy's own message is "N requested and M written")."""
    try:
        for name, arr in ds.arrays.items():
            np.save(tmp / f"{name}.npy", arr, allow_pickle=False)
            fsync_file(tmp / f"{name}.npy")
        (tmp / "meta.json").write_text(json.dumps(ds.meta, indent=2))
        fsync_file(tmp / "meta.json")
        fsync_dir(tmp)
    except OSError as e:
        raise NeuroplannerError(
            f"cannot write the dataset ({e.strerror or e}): free some space or choose another --out"
        ) from None


def load(path: Path, verify: bool = True) -> Dataset:
    """Read a dataset, refusing another format, malformed or edited metadata, a wrong shape or
    a corrupt array."""
    path = Path(path)
    meta_file = path / "meta.json"
    if not os.path.lexists(meta_file):
        if (path.parent / f".{path.name}.old").is_dir():
            raise NeuroplannerError(
                f"a save into {path} was killed: run the same `generate` again to restore it"
            )
        raise NeuroplannerError(f"{path} is not a dataset (no meta.json): run `generate` first")
    meta: Any = read_json(meta_file, "dataset")
    _check_meta(path, meta)
    arrays = {}
    for name, spec in meta["arrays"].items():
        try:
            check_regular(path / f"{name}.npy", "dataset")
            arr = np.load(path / f"{name}.npy", mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as e:
            raise NeuroplannerError(f"{path}/{name}.npy is missing or corrupt: {e}") from None
        if list(arr.shape) != spec["shape"] or str(arr.dtype) != spec["dtype"]:
            raise NeuroplannerError(
                f"{path}/{name}.npy has shape {list(arr.shape)} {arr.dtype}, "
                f"meta.json says {spec['shape']} {spec['dtype']}"
            )
        if verify and hashlib.sha256(arr.tobytes()).hexdigest() != meta["sha256"][name]:
            raise NeuroplannerError(f"{path}/{name}.npy does not match its checksum: corrupt")
        arrays[name] = arr
    return Dataset(arrays, meta, path=path.resolve())


def _check_meta(path: Path, meta: object) -> None:
    """Every key present and known, the checksum over the metadata right, the config valid,
    and the arrays described as this config makes them."""
    if not isinstance(meta, dict):
        raise NeuroplannerError(f"{path}/meta.json is not a JSON object: corrupt")
    got = meta.get("format_version")
    if str(meta.get("format", "")).startswith("neuroplanner-decisions"):
        raise NeuroplannerError(
            f"{path} is a rearrangement decision dataset: train it with --task rearrange"
        )
    if got != FORMAT_VERSION:
        hint = (
            ": regenerate it with the same `generate` command and --overwrite" if got == 1 else ""
        )
        raise NeuroplannerError(
            f"{path}: dataset format version {got}, this neuroplanner reads {FORMAT_VERSION}{hint}"
        )
    if set(meta) != META_KEYS:
        missing, extra = sorted(META_KEYS - set(meta)), sorted(set(meta) - META_KEYS)
        raise NeuroplannerError(
            f"{path}/meta.json has missing keys {missing} and unknown keys {extra}: "
            "it was not written by this neuroplanner"
        )
    if meta["meta_sha256"] != meta_checksum(meta):
        raise NeuroplannerError(
            f"{path}/meta.json does not match its checksum: it was edited or is corrupt "
            "(regenerate the dataset instead of editing it)"
        )
    cfg = GenConfig.from_dict(meta["config"])
    cfg.validate()
    want = SWAP_ARRAYS if cfg.task == "swap" else ECHO_ARRAYS
    if meta["task"] != cfg.task or sorted(meta["arrays"]) != sorted(want):
        raise NeuroplannerError(f"{path}/meta.json describes arrays that {cfg.task} does not make")
    if sorted(meta["sha256"]) != sorted(want):
        raise NeuroplannerError(f"{path}/meta.json lacks a checksum per array")
    n = meta["episodes"]
    for name, spec in meta["arrays"].items():
        if not (isinstance(spec, dict) and set(spec) == {"dtype", "shape"}) or (
            not spec["shape"] or spec["shape"][0] != n
        ):
            raise NeuroplannerError(f"{path}/meta.json: array {name} is described wrongly")
    bounds = meta["splits"]
    if not (
        isinstance(bounds, dict)
        and set(bounds) == {"train", "val", "test"}
        and bounds["train"][0] == 0
        and bounds["train"][1] == bounds["val"][0]
        and bounds["val"][1] == bounds["test"][0]
        and bounds["test"][1] == n
        and all(lo <= hi for lo, hi in bounds.values())
    ):
        raise NeuroplannerError(f"{path}/meta.json: the splits do not cover the episodes")


def swap_episode(ds: Dataset, i: int) -> dict:
    """One episode as lists for rendering: task, states, actions and failure flags."""
    enc = ds.spec.encoding
    a = ds.arrays
    n = int(a["length"][i])
    states, actions = [], []
    temp = None
    for t in range(n):
        s, tp = enc.state_of(np.asarray(a["obs"][i, t]))
        temp = tp if t == 0 else temp
        states.append(s)
        actions.append(enc.action_of(int(a["action"][i, t]), tuple(a["args"][i, t])))
    a0, b0 = states[0].positions[0], states[0].positions[1]
    task = swap_task(a0, b0, temp) if a0 and b0 and temp else None
    return {
        "task": task,
        "states": states,
        "actions": actions,
        "failed": [bool(f) for f in a["failed"][i, :n]],
    }


__all__ = ["Dataset", "GenConfig", "generate", "generate_to", "load", "save", "simulate_swap"]
