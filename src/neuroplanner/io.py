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

Paths are taken as the user means them: a symlinked output is locked, replaced and cleaned up
at the place it points to (:func:`real_path`), so two spellings of one directory share one
lock; an output file is written through its link, never over it. Files this program reads are
opened only when they are regular files (:func:`read_bytes`, :func:`read_json`): a FIFO or a
device where ``meta.json`` should be is refused instead of waited on.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import secrets
import shutil
import stat
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from neuroplanner.errors import NeuroplannerError

TMP_TAG = ".np-tmp-"
"""What marks a temp file or directory of this program: ``.NAME.np-tmp-XXXXXXXX``."""
NAME_MAX = 255
# the longest suffix this program adds to an output's name (".NAME.np-tmp-XXXXXXXX", ".NAME.old")
_SUFFIX = 1 + len(TMP_TAG) + 8


MARK = "neuroplanner"
"""What marks a PNG or GIF this program wrote (its ``Software`` text, its GIF comment), so a
later command may replace it (and a file it did not write is refused)."""
PNG_METADATA = {"Software": MARK}
"""``savefig(..., metadata=PNG_METADATA)``: every PNG this program writes."""
GIF_COMMENT = MARK.encode()
"""``Image.save(..., comment=GIF_COMMENT)``: every GIF this program writes."""
MAX_JSON_BYTES = 64 << 20  # a meta.json or config.json of this program is a few KB
MAX_JSON_DEPTH = 64  # ours nest 4 deep; json.loads recurses once per level


def real_path(path: Path | str) -> Path:
    """``path`` with its symlinks resolved, or ``path`` itself (as typed) when it has none, so
    that messages keep the user's spelling of an ordinary path."""
    path = Path(path)
    real = Path(os.path.realpath(path))
    return path if real == Path(os.path.abspath(path)) else real


def tmp_name(name: str) -> str:
    """A fresh temp name for ``name`` in the same directory."""
    return f".{name}{TMP_TAG}{secrets.token_hex(4)}"


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temp path in the same directory; on success it is fsynced and replaces ``path``."""
    path = real_path(path)  # through a link to the file it names, never over the link
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(tmp_name(path.name))
    try:
        try:
            yield tmp
        except Exception as e:  # safetensors reports a full disk as its own error type
            if type(e).__name__ == "SafetensorError" and "I/O error" in str(e):
                raise NeuroplannerError(
                    f"cannot write {path}: {e}: free some space or choose another path"
                ) from None
            raise
        fsync_file(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # the usual permissions, whatever wrote the file
        os.replace(tmp, path)
        fsync_dir(path.parent)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


@contextmanager
def atomic_dir(out: Path | str) -> Iterator[Path]:
    """Yield a new temp directory beside ``out`` (call it under ``out``'s lock); on success
    every file in it is fsynced and it is renamed to ``out`` (new, or an empty directory), so
    ``out`` appears whole or not at all, and a command that fails halfway leaves no folder."""
    out = real_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(tmp_name(out.name))
    tmp.mkdir()
    try:
        yield tmp
        for entry in os.listdir(tmp):
            fsync_file(tmp / entry)
        fsync_dir(tmp)
        os.replace(tmp, out)
        fsync_dir(out.parent)
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp)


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
    """``.NAME.lock`` beside the directory ``out`` names, symlinks resolved: every spelling of
    one output takes the one lock."""
    out = Path(os.path.realpath(out))
    return out.parent / f".{out.name}.lock"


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


def clean_temp_dirs(out: Path | str, parts: Iterable[str]) -> list[str]:
    """Remove the temp directories of output ``out`` that a killed :func:`atomic_dir` left
    (``.NAME.np-tmp-*`` holding nothing but plain files named ``parts`` or their temp names);
    call it under the output's lock. Returns their names."""
    out = real_path(out)
    parts = list(parts)
    if not out.parent.is_dir():
        return []
    removed = []
    for entry in sorted(os.listdir(out.parent)):
        p = out.parent / entry
        if not is_temp_of(entry, [out.name]) or p.is_symlink() or not p.is_dir():
            continue
        inside = list(p.iterdir())
        if all(
            (e.name in parts or is_temp_of(e.name, parts)) and e.is_file() and not e.is_symlink()
            for e in inside
        ):
            shutil.rmtree(p)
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


def check_out_file(path: Path | str, flag: str, overwrite: bool = False) -> Path:
    """Refuse an output file that cannot be written (a directory, a read-only place, something
    that is not a regular file) or that holds a file this program did not write (unless
    ``overwrite``), up front. A PNG or GIF of this program's (:data:`MARK`) is replaced."""
    path = Path(path)
    if path.name in ("", ".", ".."):
        raise NeuroplannerError(f"{flag} {str(path)!r} names no file: give a path such as out.png")
    _check_name_length(path, flag)
    if path.is_dir():
        raise NeuroplannerError(f"{flag} {path} is a directory: give a file path")
    _check_writable_parent(path, flag)
    if path.exists():
        if not path.is_file():
            raise NeuroplannerError(f"{flag} {path} is not a regular file: give a file path")
        if not os.access(path, os.W_OK):
            raise NeuroplannerError(f"{flag} {path} is not writable: choose another path")
        if not overwrite and not written_here(path):
            raise NeuroplannerError(
                f"{flag} {path} exists and was not written by neuroplanner: "
                "remove it or choose another path"
            )
    return path


def written_here(path: Path | str) -> bool:
    """Whether ``path`` is a PNG or GIF this program wrote (it carries :data:`MARK`)."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return b"tEXtSoftware\x00" + MARK.encode() in head
    if head[:6] in (b"GIF87a", b"GIF89a"):
        return b"\x21\xfe" + bytes([len(GIF_COMMENT)]) + GIF_COMMENT in head
    return False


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


# --- names of models ----------------------------------------------------------------------------
def no_such_model(run: str | Path) -> NeuroplannerError:
    """The error for a model path that does not exist here: it says where it was looked for
    and that a shipped model is named bare (``swap-memory``, not ``models/swap-memory``, which
    exists only inside the repository)."""
    from importlib.resources import files

    root = Path(str(files("neuroplanner") / "models"))
    names = sorted(p.name for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    name = Path(run).name
    if name in names:
        hint = f"the shipped model of that name is `{name}` (a bare name works anywhere)"
    else:
        hint = f"give a run directory, a checkpoint, or a shipped model: {', '.join(names)}"
    return NeuroplannerError(
        f"no checkpoint or model at {run}: no such file or directory in {Path.cwd()}; {hint}"
    )


# --- reading: regular files only ----------------------------------------------------------------
def check_regular(path: Path | str, what: str = "file") -> Path:
    """Refuse ``path`` unless it is a regular file (a FIFO would block the reader forever, a
    device would stream without end)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise NeuroplannerError(f"{path} is missing: the {what} is incomplete") from None
    except OSError as e:
        raise NeuroplannerError(f"cannot read {path}: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise NeuroplannerError(
            f"{path} is not a regular file (a FIFO, a device or a socket): the {what} is damaged"
        )
    return path


def read_bytes(path: Path | str, what: str = "file", limit: int = MAX_JSON_BYTES) -> bytes:
    """The bytes of the regular file ``path`` (at most ``limit``), opened without blocking:
    a FIFO swapped in after a check is still refused, not waited on."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise NeuroplannerError(f"{path} is missing: the {what} is incomplete") from None
    except OSError as e:
        raise NeuroplannerError(f"cannot read {path}: {e.strerror}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise NeuroplannerError(
                f"{path} is not a regular file (a FIFO, a device or a socket): "
                f"the {what} is damaged"
            )
        if st.st_size > limit:
            raise NeuroplannerError(
                f"{path} is {st.st_size:,} bytes, more than any {what} of this program "
                f"({limit:,}): it is not one"
            )
        return f.read(limit + 1)


def read_json(path: Path | str, what: str = "file") -> object:
    """The JSON value in the regular file ``path``; a :class:`NeuroplannerError` naming the
    file for anything unreadable, not JSON, or nested deeper than :data:`MAX_JSON_DEPTH`."""
    return parse_json(read_bytes(path, what), f"{path}", what)


def parse_json(raw: bytes | str, where: str, what: str = "file") -> object:
    """``json.loads`` that refuses with one line (never a ``RecursionError`` traceback)."""
    if _depth(raw) > MAX_JSON_DEPTH:
        raise NeuroplannerError(
            f"{where} nests deeper than {MAX_JSON_DEPTH} levels: it is not a {what} of this "
            "program (corrupt)"
        )
    try:
        return json.loads(raw)
    except (ValueError, RecursionError) as e:  # UnicodeDecodeError is a ValueError
        raise NeuroplannerError(f"{where} is corrupt: {e}") from None


def _depth(raw: bytes | str) -> int:
    """An upper bound on the nesting of the JSON text ``raw`` (brackets inside strings count
    too, which only makes the bound safer)."""
    data = raw.encode() if isinstance(raw, str) else raw
    depth = deepest = 0
    for b in data.translate(None, _NOT_BRACKETS):
        depth += 1 if b in b"[{" else -1
        deepest = max(deepest, depth)
    return deepest


_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")
