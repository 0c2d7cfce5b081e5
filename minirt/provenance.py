"""Where a stored result came from: the minirt commit, the command, the machine, its CPU and the versions
(:func:`record`). Files are written through :mod:`minirt.checks` (atomically)."""

from __future__ import annotations

import platform
import subprocess
import sys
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
