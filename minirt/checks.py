"""Validation and file helpers every module uses: an argument checked before any work is spent (a
``ValueError`` naming the argument and what it allows), the one way minirt reads a file it is handed
(:func:`read_file`: a regular file, not a link, of bounded size; :func:`read_json`), and the one way it
writes one, atomically (:func:`atomic_write`: a reader never sees half a file; a run, a sweep or a benchmark
killed mid-write leaves the last good file and a temp file :func:`remove_stale_temps` clears; the temp file is
made new, never opened through a link) or by appending (:func:`open_append`, never through a link)."""

from __future__ import annotations

import errno
import json
import numbers
import os
import stat
from contextlib import contextmanager
from pathlib import Path

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)  # a FIFO opens at once (and is then refused) instead of waiting
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


def shown(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (with ``...``): a message never echoes a huge input."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def open_regular(path: Path, flags: int, what: str, mode: int = 0o644) -> int:
    """A descriptor of ``path`` opened with ``flags``, never through a symbolic link and only if it is a
    regular file; else a ``ValueError`` naming it (``what``: what minirt expected there)."""
    try:
        fd = os.open(path, flags | _NOFOLLOW | _NONBLOCK | _CLOEXEC, mode)
    except FileNotFoundError:
        raise ValueError(f"no {what} at {path}") from None
    except OSError as err:
        if err.errno == errno.ELOOP or os.path.islink(path):
            raise ValueError(f"{path} is a symbolic link; minirt opens a {what} only as a regular file, "
                             "never through a link") from None
        raise ValueError(f"cannot open {path} ({err.strerror})") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file (a FIFO, device or socket)"
        raise ValueError(f"{path} is {kind}; a {what} is a regular file")
    return fd


def read_file(path, max_bytes: int, what: str = "file") -> bytes:
    """The bytes of the file ``path`` that minirt was handed (a run's files, an archive's, a results file, a
    sweep file, a checkpoint): a regular file, not a symbolic link, of at most ``max_bytes``. Anything else
    is a ``ValueError`` naming the file, at once: a FIFO does not block, ``/dev/zero`` is not read."""
    path = Path(path)
    fd = open_regular(path, os.O_RDONLY, what)
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(fd).st_size
        if size > max_bytes:
            raise ValueError(f"{path} is larger than {max_bytes:,} bytes ({size:,}); a {what} has at most "
                             f"{max_bytes:,}")
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(f"{path} is larger than {max_bytes:,} bytes; a {what} has at most {max_bytes:,}")
    return data


def _unique_keys(pairs):
    """A JSON object's pairs as a dict, refusing a key given twice (the last would win, silently)."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"the key {shown(key, 40)} appears twice")
        out[key] = value
    return out


def parse_json(text: str, where) -> object:
    """``text`` as JSON, a ``ValueError`` naming ``where`` if it is not: malformed, a key given twice, or
    nested too deeply. (``NaN``, which :func:`write_json` writes for a float nan, reads back as one.)"""
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as err:
        raise ValueError(f"{where}: not JSON ({err.msg} at line {err.lineno})") from None
    except RecursionError:
        raise ValueError(f"{where}: nested too deeply to be a file of minirt") from None
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


MAX_JSON_BYTES = 64 * 2**20
"""The largest JSON file minirt reads back (a run's provenance is a few KB)."""


def read_json(path, what: str = "JSON file", kind: type = dict):
    """The JSON file ``path`` (read by :func:`read_file`, parsed by :func:`parse_json`), which must hold a
    ``kind`` (an object by default); else a ``ValueError`` naming the file."""
    data = read_file(path, MAX_JSON_BYTES, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path} is not UTF-8 text (byte {err.start}); not a {what}") from None
    value = parse_json(text, path)
    if not isinstance(value, kind):
        raise ValueError(f"{path}: a {what} holds a JSON {'object' if kind is dict else kind.__name__}; "
                         f"got {type(value).__name__}")
    return value


@contextmanager
def open_append(path, what: str = "file", **kwargs):
    """``path`` opened to append text (``kwargs``: as ``open``'s), made if missing, never through a link
    and only if it is a regular file (else a ``ValueError``); yields the file and whether it was new (empty)."""
    path = Path(path)
    fd = open_regular(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, what)
    new = os.fstat(fd).st_size == 0
    with naming(path), os.fdopen(fd, "a", **kwargs) as f:
        yield f, new


def check_positive_int(name: str, value, minimum: int = 1, maximum: int | None = None) -> int:
    """Return ``value`` as an int if it is an integer >= ``minimum`` (and <= ``maximum``, where one is
    given), else raise ``ValueError``."""
    if maximum is None:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
            raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
        return int(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not minimum <= value <= maximum:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:40] + "..."
        over = ", over that limit" if isinstance(value, numbers.Integral) and value > maximum else ""
        raise ValueError(f"{name} must be an integer in {minimum}..{maximum:,}; got {shown}{over}")
    return int(value)


@contextmanager
def atomic_write(path, mode: str = "w", **kwargs):
    """Open a temp file beside ``path`` for writing; on a clean exit it is renamed onto ``path``, on an
    error removed. A reader never sees a half-written file; the folder is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        tmp.unlink(missing_ok=True)  # a stale one (or a link planted there) is removed, never written through
        with naming(path):
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644)
        with naming(path), os.fdopen(fd, mode, **kwargs) as f:
            yield f
        tmp.replace(path)  # a rename: a link at path is replaced, not followed
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def naming(path):
    """Re-raise an ``OSError`` that names no file (a full disk, an I/O error while writing) naming ``path``."""
    try:
        yield
    except OSError as err:
        if err.filename is None and err.errno is not None:
            raise OSError(err.errno, err.strerror, str(path)) from None
        raise


def check_writable(folder, name: str, shown=None) -> Path:
    """Refuse, before any work is spent, a ``folder`` that cannot be made or written in: a file on the
    way, a read-only file system, no permission (a ``ValueError`` naming the argument ``name``).
    Nothing is created; the nearest existing folder on the way is what is checked. ``shown``: the
    path the message names (default ``folder``)."""
    folder = Path(folder)
    shown = folder if shown is None else shown
    for part in (folder, *folder.parents):
        if not part.exists():
            continue
        if not part.is_dir():
            raise ValueError(f"{name} {shown} cannot be made: {part} is a file")
        if not os.access(part, os.W_OK | os.X_OK):
            if os.statvfs(part).f_flag & os.ST_RDONLY:
                raise ValueError(f"{name} {shown} cannot be written: {part} is on a read-only file system")
            raise ValueError(f"{name} {shown} cannot be written: no permission to write in {part}")
        break
    return folder


def check_output_file(path, name: str = "out", overwrite: bool = True) -> Path:
    """Refuse, before any work is spent, an output file that cannot be written: a folder there, or
    a folder on the way that cannot be made or written in (:func:`check_writable`); with
    ``overwrite=False`` also a file that is already there (a command's ``--overwrite`` flag)."""
    path = Path(path)
    if not overwrite and path.exists():
        raise ValueError(f"{name} {path} exists; pass --overwrite to replace it")
    if path.is_dir():
        raise ValueError(f"{name} {path} is a folder; give the path of a file to write")
    check_writable(path.parent, name, shown=path)
    return path


def remove_stale_temps(folder) -> list[Path]:
    """Remove the temp files that :func:`atomic_write` left in ``folder`` when its process was killed
    (their process is gone); returns them. A temp file of a live process is left alone."""
    removed = []
    for tmp in Path(folder).glob("*.*.tmp"):
        pid = tmp.name.rsplit(".", 2)[-2]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
            continue  # alive: its writer may still rename it
        except ProcessLookupError:
            pass
        except PermissionError:
            continue  # alive, another user's
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


def write_json(path, data) -> None:
    """Write ``data`` as JSON, atomically (:func:`atomic_write`)."""
    with atomic_write(path) as f:
        f.write(json.dumps(data, indent=2, default=str))
