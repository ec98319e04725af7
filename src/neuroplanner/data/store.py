"""A dataset on disk: a directory of ``meta.json`` plus one ``.npy`` per array, written
atomically (temp directory, fsync, rename), a killed save recovered, a user's own files never
replaced, and every array and the metadata checked against their checksums on load."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from neuroplanner.data.config import (
    ECHO_ARRAYS,
    FORMAT_VERSION,
    META_KEYS,
    SWAP_ARRAYS,
    Dataset,
    GenConfig,
)
from neuroplanner.errors import NeuroplannerError
from neuroplanner.io import (
    TMP_TAG,
    check_regular,
    fsync_dir,
    fsync_file,
    output_lock,
    read_json,
    real_path,
    tmp_name,
)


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
