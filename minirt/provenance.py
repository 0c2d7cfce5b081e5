"""Where a stored result came from (the minirt commit, the command, the machine, versions), and the one
way minirt writes a file: atomically. Runs, sweeps and benchmarks all write through here."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path


def checkout_root() -> Path | None:
    """The repository checkout minirt runs from (an editable install or the source tree), or None
    for an installed wheel, even one inside some other repository."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "pyproject.toml").exists() else None


def git_commit() -> str:
    """The minirt checkout's commit, with ``-dirty`` if tracked files differ; ``unknown`` when minirt
    does not run from a git checkout of itself (an installed wheel: its version is in the provenance)."""
    here = checkout_root()
    if here is None:
        return "unknown"
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=here,
                                timeout=10).stdout.strip()
        if not commit:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=here, timeout=10).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@lru_cache(maxsize=None)  # a page asks it for every row of every table; a commit's history does not change
def commit_descends(commit: str, ancestor: str) -> bool | None:
    """Whether ``commit`` (a stored id, perhaps short, perhaps ``-dirty``) contains ``ancestor`` in its
    history, asked of the minirt checkout's git; None where git cannot tell (no checkout, unknown id)."""
    here = checkout_root()
    if here is None:
        return None
    try:
        done = subprocess.run(["git", "merge-base", "--is-ancestor", ancestor, commit.removesuffix("-dirty")],
                              capture_output=True, cwd=here, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return {0: True, 1: False}.get(done.returncode)


def command_line() -> str:
    """The command that is running, as a user would type it."""
    if sys.argv and sys.argv[0].endswith("__main__.py"):
        return " ".join(["python -m minirt"] + sys.argv[1:])
    return " ".join(sys.argv)


def versions() -> dict:
    """The versions a result depends on: minirt, Python, torch, numpy, gymnasium."""
    import gymnasium
    import numpy
    import torch

    from . import __version__

    return {"minirt": __version__, "python": platform.python_version(), "torch": torch.__version__,
            "numpy": numpy.__version__, "gymnasium": gymnasium.__version__}


def cpu_model() -> str:
    """The CPU's model name (from ``/proc/cpuinfo`` where there is one, else ``platform.processor()``)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu() -> str:
    """The CPU a result was computed on, as far as its numbers depend on it: the model and the vector
    instructions torch's kernels use (e.g. ``"AMD EPYC (AVX2)"``). Float results agree to the last digit
    only between runs with the same value here (and the same thread count)."""
    import torch

    return f"{cpu_model()} ({torch.backends.cpu.get_cpu_capability()})"


def record(command: str | None = None, **fields) -> dict:
    """The provenance a stored result starts from: the command (default: the one running), the
    minirt commit, the machine, its CPU (:func:`cpu`) and :func:`versions`; ``fields`` are added (and
    may replace these)."""
    return {"command": command or command_line(), "minirt_commit": git_commit(), "machine": platform.platform(),
            "cpu": cpu(), "versions": versions(), **fields}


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
