"""Every command the README gives runs, as written, on a clean copy of the repository.

The commands are read from the README's shell blocks, so a command added there without a way to run
it here fails :func:`test_every_readme_command_has_a_runner`. Each runs in bash in a clean copy
(``conftest.clean_copy``) with ``.venv`` activated, exactly as written; where a command trains or
measures for hours, the test appends the flags of :data:`CUTS`, which cut its steps down (argparse
keeps the last value of a flag). The course page's commands run in ``tests/test_assignments.py``
(they share its autograder build), ``make lab`` in ``tests/test_lab.py``, and ``make book`` /
``make test`` are the stages of ``make test`` itself (:func:`test_make_test_runs_every_stage`).
The ``pip install`` lines are not run: they need PyTorch's package index, which this project's
machines cannot reach; ``tests/test_packaging.py`` builds the wheel and installs it offline instead.
"""
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, shell_commands, shell_environment

README = ROOT / "README.md"


def words(command: str) -> list[str]:
    return shlex.split(command, comments=True)


# How each README command is run: the test that runs it, and what it appends (None: nothing).
TRAIN_CUT = "--steps 2048 --eval-episodes 2"  # 2 PPO iterations instead of 2,000,000 steps, 2 episodes per evaluation
RUNNERS = {
    ("make", "book"): "test_make_test_runs_every_stage",
    ("make", "test"): "test_make_test_runs_every_stage",
    ("make", "venv"): "test_readme_command_runs_as_written",
    ("make", "lab"): "tests/test_lab.py",
    ("python", "-m", "minirt", "train"): "test_readme_command_runs_as_written",
    ("python", "-m", "minirt", "sweep"): "test_readme_command_runs_as_written",
    ("python", "-m", "minirt", "bench-inference"): "test_readme_command_runs_as_written",
    ("python", "-m", "minirt", "bench-training"): "test_readme_command_runs_as_written",
    ("pip", "install"): "tests/test_packaging.py (not as written: no network to PyTorch's index)",
}
CUTS = {  # the flags appended to a command that would run for hours
    ("python", "-m", "minirt", "train"): TRAIN_CUT,
    ("python", "-m", "minirt", "bench-inference"): "--layers 1 3 --batches 1 --threads 1 --repeats 3",
    ("python", "-m", "minirt", "bench-training"): "--algos sac --sac-steps 1010 --repeats 1 --precision fp32",
}


def runner(command: str):
    for prefix, how in RUNNERS.items():
        if tuple(words(command)[:len(prefix)]) == prefix:
            return prefix, how
    return None, None


def test_every_readme_command_has_a_runner():
    commands = shell_commands(README)
    assert len(commands) >= 10, commands
    missing = [c for c in commands if runner(c)[0] is None]
    assert not missing, f"README commands that no test runs: {missing}"


RUN_HERE = [c for c in shell_commands(README) if runner(c)[1] == "test_readme_command_runs_as_written"]


@pytest.mark.parametrize("command", RUN_HERE, ids=[c[:60] for c in RUN_HERE])
def test_readme_command_runs_as_written(clean_copy, command):
    prefix, _ = runner(command)
    cut = CUTS.get(prefix)
    out = words(command)[words(command).index("--out") + 1] if "--out" in words(command) else None
    kernel = Path(sys.prefix) / "share" / "jupyter" / "kernels" / "python3" / "kernel.json"
    kernel_before = kernel.read_bytes()
    if prefix == ("make", "venv"):
        command += ' && python -c "import minirt, sys; print(sys.prefix)"'
    line = command.split(" #")[0] + (f" {cut}" if cut else "")  # the flag goes before the comment
    done = subprocess.run(["bash", "-c", line], cwd=clean_copy, env=shell_environment(clean_copy),
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"{line}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    assert kernel.read_bytes() == kernel_before, "a command in the copy rewrote the environment's kernel spec"
    if prefix == ("make", "venv"):
        assert Path(done.stdout.strip().splitlines()[-1]).resolve() == (clean_copy / ".venv").resolve()
    elif prefix[-1] == "train":
        provenance = json.loads((clean_copy / out / "provenance.json").read_text())
        assert provenance["config"]["total_steps"] == 2048 and (clean_copy / out / "eval.csv").exists()
    elif prefix[-1] == "sweep":
        if "--status" in command:  # one line per run, then the counts
            assert re.search(r"^\d+ archived, \d+ finished, \d+ partial, \d+ not started", done.stdout.splitlines()[-1])
        else:  # the runs it asks for are archived: only re-aggregated, to the same summary, byte for byte
            name = Path(words(command)[4]).stem
            assert (clean_copy / "results" / f"{name}.csv").read_bytes() == (ROOT / "results" / f"{name}.csv").read_bytes()
    elif prefix[-1].startswith("bench"):
        data = json.loads((clean_copy / out).read_text())
        assert data["minirt_commit"] and data["wall_time_s"] > 0
        again = subprocess.run(["bash", "-c", line.replace(" --overwrite", "")], cwd=clean_copy,
                               env=shell_environment(clean_copy), capture_output=True, text=True, timeout=120)
        assert again.returncode == 2 and again.stderr.strip().splitlines()[-1].startswith("error:"), again.stderr
        assert "--overwrite" in again.stderr


def test_make_test_runs_every_stage():
    """``make test`` (which ``.ci/run`` calls) runs the units, nbval, both books and the browser check."""
    assert (ROOT / ".ci" / "run").read_text().strip().endswith("make test")
    makefile = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^test:.*\n\t(.*)", makefile, flags=re.M).group(1)
    assert recipe.split()[-6:] == ["venv", "unit", "nbval", "book", "book-student", "browser-check"], recipe
    assert re.search(r"^NBVAL_CAPABILITIES \?= (\S+ \S+)", makefile, flags=re.M), "nbval under two capabilities"


def test_the_readme_states_the_stored_training_speed():
    """The README's hours for the 2,000,000-step example come from the stored benchmark."""
    bench = json.loads((ROOT / "results" / "bench_training_cpu.json").read_text())
    (row,) = [r for r in bench["results"] if r["algo"] == "ppo" and r["precision"] == "fp32"]
    text = " ".join(README.read_text().split())
    rate = row["pipelined_steps_per_s"]
    hours = re.search(r"2,000,000 agent steps: about ([\d.]+) h with one torch thread \(the default\) at the (\d+) steps/s", text)
    assert hours, "the README's sentence on the train example's time"
    assert int(hours.group(2)) == round(rate) and float(hours.group(1)) == round(2e6 / rate / 3600, 1)
    minutes = re.search(r"Add `--steps 20000` to try it in about (\d+) s", text)
    assert minutes and int(minutes.group(1)) == round(20000 / rate, -1)


def test_every_make_target_the_readme_names_exists_and_is_run():
    """The README's inline ``make <target>`` mentions name Makefile targets, each run by a test or a stage."""
    makefile = (ROOT / "Makefile").read_text()
    targets = set(re.findall(r"^([\w-]+):", makefile, flags=re.M))
    named = set(re.findall(r"`make ([\w-]+)", README.read_text()))
    assert named and named <= targets, named - targets
    run = {"book", "test", "book-student", "check-book", "assets", "venv", "lab", "assignments", "notebooks"}
    assert named <= run, f"README targets no test runs: {named - run}"


def test_make_notebooks_re_executes_a_chapter(clean_copy):
    """``make notebooks`` with ``NOTEBOOKS`` naming one short chapter (all seven take minutes; nbval
    executes every chapter anyway): it runs in quick mode and stores outputs without an error."""
    chapter = clean_copy / "notebooks" / "03_markov_augmentation.ipynb"
    before = chapter.read_bytes()
    done = subprocess.run(["bash", "-c", "make notebooks NOTEBOOKS=notebooks/03_markov_augmentation.ipynb"],
                          cwd=clean_copy, env=shell_environment(clean_copy), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    cells = [c for c in json.loads(chapter.read_text())["cells"] if c["cell_type"] == "code"]
    assert all(c.get("outputs") is not None for c in cells) and any(c["outputs"] for c in cells)
    assert not [o for c in cells for o in c["outputs"] if o["output_type"] == "error"]
    assert chapter.read_bytes() != before  # written again (execution times at least)
