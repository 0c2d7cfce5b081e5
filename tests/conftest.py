import warnings
from pathlib import Path

import pytest
import torch


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    warnings.filterwarnings("ignore", category=DeprecationWarning)


ROOT = Path(__file__).resolve().parents[1]


def script(name: str):
    """The module of ``scripts/<name>.py``, loaded from its file (``scripts/`` never joins ``sys.path``:
    its ``nbval.py`` would hide the nbval package). Registered under ``name``, as ``python scripts/x.py``
    finds its siblings: load a script's siblings before it (``grading`` imports ``sandbox``)."""
    import importlib.util
    import sys

    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.fixture(scope="session")
def clean_copy(tmp_path_factory):
    """A clean checkout of the working tree, as a new user's clone has it: the files git tracks (and
    new ones it does not ignore), no build outputs, and ``.venv`` the environment running the tests
    (a link to it, so that the README's commands run as written without a second install). Make sees
    that environment as set up: the copy's ``requirements.txt`` and ``pyproject.toml`` are given
    the time of the environment's stamp, so that no command reinstalls anything into it."""
    import os
    import shutil
    import subprocess
    import sys

    prefix = Path(sys.prefix)
    stamp = prefix / ".minirt-installed"
    if not stamp.exists():
        pytest.skip(f"the tests run in an environment that make did not set up ({prefix}): run them with make")
    kernel = prefix / "share" / "jupyter" / "kernels" / "python3" / "kernel.json"
    if not kernel.exists() or kernel.stat().st_mtime < stamp.stat().st_mtime:
        # make in the copy would write the kernel spec again, into the environment, naming the copy's path
        pytest.fail(f"the environment's notebook kernel ({kernel}) is missing or older than its install: run "
                    "make venv (or make unit, which makes both) first")
    copy = tmp_path_factory.mktemp("clean") / "minirt"
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():  # a tracked file deleted in the working tree is not copied
            (copy / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, copy / name)
    (copy / ".venv").symlink_to(prefix, target_is_directory=True)
    made = stamp.stat().st_mtime
    for name in ("requirements.txt", "pyproject.toml"):
        os.utime(copy / name, (made - 1, made - 1))
    return copy


def shell_environment(copy):
    """The environment of a shell in which ``.venv`` is activated, in ``copy``."""
    import os

    venv = copy / ".venv"
    return {**os.environ, "VIRTUAL_ENV": str(venv), "PATH": f"{venv / 'bin'}{os.pathsep}{os.environ['PATH']}",
            "MINIRT_QUICK": "1"}


def shell_commands(page, languages=("sh", "bash")) -> list[str]:
    """The commands of ``page``'s shell blocks, one per line after joining ``\\``-continued lines,
    comments and blank lines left out (the text as bash would run it, comments kept at the end)."""
    import re
    import shlex

    commands = []
    for language, block in re.findall(r"```(\w+)\n(.*?)```", page.read_text(), flags=re.S):
        if language not in languages:
            continue
        for line in block.replace("\\\n", " ").splitlines():
            if shlex.split(line, comments=True):
                commands.append(" ".join(line.split()))
    return commands


def pytest_collection_modifyitems(config, items):
    """``make unit`` runs ``--dist loadgroup``: a test without an ``xdist_group`` mark is grouped with
    its file (one file's module fixtures, e.g. the archives' re-runs, are built once, as ``loadfile``
    would); a file may split its tests into groups of its own (tests/test_assignments.py does, by
    assignment, so that its gradings run on both workers)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
