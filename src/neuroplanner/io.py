"""Safe output: atomic writes, an exclusive lock per output, and checks before any work starts.

Every file this program writes goes through :func:`atomic_path`: it is written to a temp file
beside the target (named ``.NAME.np-tmp-XXXXXXXX``), fsynced, renamed over the target, and the
directory is fsynced, so a kill or a power cut leaves either the old file or the new one.
Every output directory a command writes is held under :func:`output_lock` (an OS ``flock`` on
``.NAME.lock`` beside it, removed when done), so two commands never write one output at once:
the second one stops with a :class:`NeuroplannerError`. Temp files left by a killed run are
recognised by their names and removed by :func:`clean_temps` under that lock; nothing else is
ever removed (temp names of older versions, ``.NAME.XXXXXXXX``, are left alone: a user's file
could look the same).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import secrets
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from neuroplanner.errors import NeuroplannerError

TMP_TAG = ".np-tmp-"
"""What marks a temp file or directory of this program: ``.NAME.np-tmp-XXXXXXXX``."""
NAME_MAX = 255
# the longest suffix this program adds to an output's name (".NAME.np-tmp-XXXXXXXX", ".NAME.old")
_SUFFIX = 1 + len(TMP_TAG) + 8


def tmp_name(name: str) -> str:
    """A fresh temp name for ``name`` in the same directory."""
    return f".{name}{TMP_TAG}{secrets.token_hex(4)}"


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temp path in the same directory; on success it is fsynced and replaces ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(tmp_name(path.name))
    try:
        yield tmp
        fsync_file(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # the usual permissions, whatever wrote the file
        os.replace(tmp, path)
        fsync_dir(path.parent)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Make a rename or a new entry in ``path`` durable (a no-op where directories can't sync)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as e:
        if e.errno not in (errno.EINVAL, errno.ENOTSUP):
            raise
    finally:
        os.close(fd)


def write_text(path: Path | str, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: Path | str, obj: object) -> None:
    write_text(path, json.dumps(obj, indent=2) + "\n")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# --- locks ---------------------------------------------------------------------------------------
_HELD: dict[str, int] = {}  # lock file -> depth, so a command may re-enter its own lock


def lock_file(out: Path) -> Path:
    out = Path(out)
    return out.absolute().parent / f".{out.name}.lock"


@contextmanager
def output_lock(out: Path | str, what: str = "output") -> Iterator[None]:
    """Hold an exclusive OS lock on ``out`` (``flock`` on ``.NAME.lock`` beside it) or refuse.

    The lock dies with the process, so a killed command never leaves ``out`` locked; a lock
    file left by a kill is reused. The holder removes the file when done, and a command that
    locked a file just removed (its inode is no longer at the path) tries again.
    """
    path = lock_file(Path(out))
    key = str(path)
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    fd = _acquire(path, out, what)
    _HELD[key] = 1
    try:
        yield
    finally:
        del _HELD[key]
        with suppress(OSError):
            os.unlink(path)
        os.close(fd)  # closing releases the flock


def _acquire(path: Path, out: Path | str, what: str) -> int:
    while True:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as e:
            raise NeuroplannerError(
                f"cannot lock {out}: {e.strerror}: choose another {what}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise NeuroplannerError(
                f"another neuroplanner command is writing {out}: "
                f"wait for it to finish or choose another {what}"
            ) from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder before us removed it: lock the new file


# --- temp files left by a kill -------------------------------------------------------------------
def is_temp_of(entry: str, names: Iterable[str] | None = None) -> bool:
    """Whether ``entry`` is a temp name this program makes for one of ``names`` (any name when
    ``names`` is None)."""
    if names is None:
        return entry.startswith(".") and TMP_TAG in entry
    return any(entry.startswith(f".{n}{TMP_TAG}") for n in names)


def clean_temps(directory: Path, names: Iterable[str] | None = None) -> list[str]:
    """Remove the temp *files* of ``names`` in ``directory`` (call it under the output's lock).

    Only plain files with this program's temp names for the given names go; returns them.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    names = None if names is None else list(names)
    removed = []
    for entry in sorted(os.listdir(directory)):
        p = directory / entry
        if is_temp_of(entry, names) and p.is_file() and not p.is_symlink():
            p.unlink()
            removed.append(entry)
    return removed


# --- checks before work starts -----------------------------------------------------------------
def check_out_dir(out: Path | str, flag: str = "--out") -> Path:
    """Refuse an output directory that cannot be written, before any work is done."""
    out = Path(out)
    if out.name in ("", ".", "..") or str(out) in (".", "..", "/"):
        raise NeuroplannerError(
            f"{flag} {str(out)!r} names no new directory: give a path such as data/swap"
        )
    _check_name_length(out, flag)
    if out.exists() and not out.is_dir():
        raise NeuroplannerError(f"{flag} {out} is a file, not a directory: choose another path")
    _check_writable_parent(out, flag)
    if out.is_dir() and not _can_create_in(out):
        raise NeuroplannerError(f"{flag} {out} is not writable: choose another path")
    return out


def check_out_file(path: Path | str, flag: str) -> Path:
    """Refuse an output file that cannot be written (a directory, a read-only place), up front."""
    path = Path(path)
    if path.name in ("", ".", ".."):
        raise NeuroplannerError(f"{flag} {str(path)!r} names no file: give a path such as out.png")
    _check_name_length(path, flag)
    if path.is_dir():
        raise NeuroplannerError(f"{flag} {path} is a directory: give a file path")
    _check_writable_parent(path, flag)
    if path.exists() and not os.access(path, os.W_OK):
        raise NeuroplannerError(f"{flag} {path} is not writable: choose another path")
    return path


def _check_name_length(path: Path, flag: str) -> None:
    for part in path.parts:
        if len(os.fsencode(part)) + _SUFFIX > NAME_MAX:
            raise NeuroplannerError(
                f"{flag}: the name {part[:40]!r}... is too long "
                f"(at most {NAME_MAX - _SUFFIX} bytes per name)"
            )
    if len(os.fsencode(str(path.absolute()))) + _SUFFIX > 4000:
        raise NeuroplannerError(f"{flag}: the path is too long (at most ~4000 bytes)")


def _check_writable_parent(path: Path, flag: str) -> None:
    """The nearest existing ancestor must be a writable directory (we create the rest)."""
    anc = path.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise NeuroplannerError(f"{flag} {path}: {anc} is a file, not a directory")
    if not _can_create_in(anc):
        raise NeuroplannerError(f"{flag} {path}: {anc} is not writable: choose another path")


def _can_create_in(directory: Path) -> bool:
    """Try it: ``os.access`` says yes to root on a read-only mount."""
    probe = directory / tmp_name("probe")
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True
