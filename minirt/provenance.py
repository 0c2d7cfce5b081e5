"""Where a stored result came from: the minirt commit, the command, versions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def git_commit() -> str:
    """The minirt checkout's commit, with ``-dirty`` if tracked files differ; ``unknown`` when minirt
    does not run from a git checkout of itself (an installed wheel: its version is in the provenance)."""
    here = Path(__file__).resolve().parent
    if not (here.parent / "pyproject.toml").exists():  # site-packages, even inside some other repository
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


def command_line() -> str:
    """The command that is running, as a user would type it."""
    if sys.argv and sys.argv[0].endswith("__main__.py"):
        return " ".join(["python -m minirt"] + sys.argv[1:])
    return " ".join(sys.argv)


def write_json(path, data) -> None:
    """Write ``data`` as JSON atomically: to a temp file beside ``path``, then renamed onto it.

    A reader never sees a half-written file; the folder is created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str))
    tmp.replace(path)
