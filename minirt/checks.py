"""Validation and file helpers every module uses: an argument checked before any work is spent (a
``ValueError`` naming the argument and what it allows), and the one way minirt writes a file, atomically
(:func:`atomic_write`: a reader never sees half a file; a run, a sweep or a benchmark killed mid-write leaves
the last good file and a temp file :func:`remove_stale_temps` clears)."""

from __future__ import annotations

import json
import numbers
import os
from contextlib import contextmanager
from pathlib import Path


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
        with naming(path), open(tmp, mode, **kwargs) as f:
            yield f
        tmp.replace(path)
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
