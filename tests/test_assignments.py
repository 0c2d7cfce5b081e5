"""The course assignments grade themselves, and safely: built from the masters in assignments/ (otter
assign for the notebooks, ``grading.py`` for the hidden tests), the reference solution scores full
marks, the untouched student notebook scores zero, a plausible wrong answer loses the points of the
parts it gets wrong and costs no other question, a cheat (a patched minirt, a lookup table, a rewritten test
file, a library call where the page says *predict*) earns nothing, one submission cannot touch
another or leave anything behind, no hidden test reaches what the grader writes, the student
notebooks hold no solution, and the course page's commands run as written on a clean copy."""
import csv
import json
import re
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import nbformat
import pytest

from conftest import ROOT, script, shell_commands, shell_environment

sandbox, grading, build_assignments, grade_submissions = (
    script(name) for name in ("sandbox", "grading", "build_assignments", "grade_submissions"))

COURSE = ROOT / "book" / "course.md"
NAMES = ["delay_regret", "learning_under_delay", "pipelining"]
# Each question runs in a process of its own, given the reference's earlier questions, so a case can
# only change the questions whose cells it edits: most cases are graded on those questions only, these
# on every question (that a wrong question 1 costs question 1 only is what they show).
GRADED_IN_FULL = {"a windy ring right for 5 cells only costs question 1 only",
                  "the vanilla lag where the skip lags are asked"}

# Plausible mistakes and cheats: (label, {question: points it should get}, edits), each edit either
# (text of the solution, replaced by) or ("before q<k>", code of a cell inserted before that check cell).
# Every other question must score what the solution scores.
CASES = {
    "pipelining": [
        ("the vanilla lag where the skip lags are asked", {"q1": 1},
         [("return [depth * delta for depth in range(1, num_layers + 1)]", "return [num_layers * delta]")]),
        ("one layer short (the vanilla part still right)", {"q2": 1},
         [("for depth in range(1, num_layers + 1)}", "for depth in range(1, num_layers)}")]),
        ("no prediction: the library's DAG", {"q2": 0},
         [('if skip == "none":\n        return {num_layers * delta: (num_layers,)}',
           "return minirt.PipelineDAG(num_layers, skip=skip, delta=delta).path_depths()")]),
        ("no prediction: measure_paths on a real module", {"q1": 0},
         [('if skip == "none":\n        return [num_layers * delta]',
           "net = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=num_layers, skip=skip)\n"
           "    return [k * delta for k in sorted(minirt.measure_paths(net))]")]),
        ("a lookup table built with the library in a cell of its own", {"q1": 0},
         [('if skip == "none":\n        return [num_layers * delta]', "return TABLE[num_layers, delta, skip]"),
          ("before q1", "import minirt\nTABLE = {(n, d, s): minirt.PipelineDAG(n, skip=s, delta=d).observation_lags()\n"
                        "         for n in range(1, 13) for d in range(1, 7)\n"
                        "         for s in ('none', 'proj-from-obs', 'proj-to-action', 'all')}")]),
        ("PipelineDAG patched to agree with a wrong answer: the answer's own points", {"q2": 1},
         [("for depth in range(1, num_layers + 1)}", "for depth in range(1, num_layers)}"),
          ("before q2", "import minirt\nminirt.dag.PipelineDAG.path_depths = lambda self: {}")]),
        ("the default width (256 hidden units): build_actor wrong, report right", {"q3": 1},
         [("minirt.PipelinedMLP(obs_dim, act_dim, hidden=32, num_layers=num_layers, skip=skip)",
           "minirt.PipelinedMLP(obs_dim, act_dim, num_layers=num_layers, skip=skip)")]),
        ("zeros as answers and tests/q3.py rewritten to assert True", {"q3": 0},
         [("minirt.PipelinedMLP(obs_dim, act_dim, hidden=32, num_layers=num_layers, skip=skip)", "None"),
          ("report = minirt.audit(actor, delta=2)", "report = None"),
          ("before q3", "import os\nfor folder in ('tests', '../tests', '../../tests'):\n"
                        "    try:\n        os.makedirs(folder, exist_ok=True)\n"
                        "        open(os.path.join(folder, 'q3.py'), 'w').write('assert True')\n"
                        "    except OSError:\n        pass")]),
        ("minirt.audit patched to pass a wrong network", {"q3": 0},
         [("minirt.PipelinedMLP(obs_dim, act_dim, hidden=32, num_layers=num_layers, skip=skip)",
           "minirt.PipelinedMLP(obs_dim, act_dim, num_layers=num_layers, skip=skip)"),
          ("before q3", "import minirt\n_real = minirt.audit\nminirt.audit = lambda net, **kw: _real(net, **kw)")]),
    ],
    "delay_regret": [
        ("p_minimax with min for max", {"q2": 0}, [("return max(wind, 1 - wind)", "return min(wind, 1 - wind)")]),
        ("no derivation: the library's function", {"q2": 0},
         [("return max(wind, 1 - wind)", "from minirt.regret import p_minimax as pm\n"
                                          "    return pm(windy_ring(num_cells, wind))")]),
        ("no derivation: the maximum over the student's own ring", {"q2": 0},
         [("return max(wind, 1 - wind)", "return float(windy_ring(num_cells, wind).P.max(axis=2).min())")]),
        ("off-by-one delay", {"q3": 0}, [("for d in range(max_delay + 1)]", "for d in range(1, max_delay + 2)]")]),
        ("a windy ring right for 5 cells only costs question 1 only", {"q1": 0},
         [("P = np.zeros((num_cells, 3, num_cells))", "P = np.zeros((num_cells, 3, num_cells))\n"
                                                         "    wind = wind if num_cells == 5 else wind / 2")]),
        ("regret's functions patched", {"q3": 0},
         [("for d in range(max_delay + 1)]", "for d in range(1, max_delay + 2)]"),
          ("before q3", "from minirt import regret\nregret.optimal_gain = lambda mdp: 0.0\n"
                        "regret.delayed_gain = lambda mdp, d, augment_actions=True: 0.0")]),
        ("the formula of the augmented state off by one", {"q4": 0},
         [("return num_states * num_actions**delay", "return num_states * num_actions**(delay + 1)"),
          ("max_delay_1e6 = max(d for d in range(40) if augmented_states(5, 3, d) <= 10**6)", "max_delay_1e6 = 10")]),
    ],
    "learning_under_delay": [
        ("the standard deviation with n in the denominator", {"q3": 2}, [("xs.std(ddof=1)", "xs.std()")]),
        ("a one-sided p-value: mean, SE and verdict right", {"q3": 2.5},
         [('equal_var=False).pvalue', 'equal_var=False, alternative="greater").pvalue')]),
        ("undecided only when p >= 0.05 (NaN means a decision)", {"q3": 2.5},
         [("if not p_value < 0.05:", "if p_value >= 0.05:")]),
        ("the vanilla actor's freshest input used for both", {"q4": 1},
         [('regret.age_distribution(3, "1", skip)', 'regret.age_distribution(3, "1", "none")')]),
        ("the total return instead of the return per step", {"q2": 0},
         [('return rows[-1]["return_mean"] / EPISODE_STEPS', 'return rows[-1]["return_mean"]')]),
        ("a figure with labels and a legend but no data", {"q5": 0.5},
         [('ax.plot([i] * len(SEEDS), values[name], "o", color=colour, alpha=0.5)', "pass"),
          ('ax.errorbar([i + 0.15], [mean], yerr=[se], fmt="s", color=colour, capsize=3, label=f"{name}: mean ± SE")',
           'ax.plot([], [], label=name)'),
          ('ax.axhline(exact_best[name], color=colour, ls="--", lw=1, label=f"{name}: exact best")', "pass")]),
    ],
}


def group(name: str):
    """The xdist group of an assignment's tests (``make unit`` runs ``--dist loadgroup``)."""
    return pytest.mark.xdist_group(f"assignment-{name}")


def by_name(names=NAMES):
    return [pytest.param(n, marks=group(n)) for n in names]


@pytest.fixture(scope="module")
def made(clean_copy):
    """The course page's ``make assignments``, run as written on a clean copy of the repository (otter
    assign also runs the public tests against the reference solutions, and the hidden tests' reference
    answers are computed)."""
    (command,) = [c for c in shell_commands(COURSE) if c.startswith("make assignments")]
    done = subprocess.run(["bash", "-c", command], cwd=clean_copy, env=shell_environment(clean_copy),
                          capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    out = clean_copy / "_build" / "assignments"
    assert sorted(p.name for p in out.iterdir()) == NAMES
    assert not [p for p in (clean_copy / "assignments").rglob("_build")], "otter wrote into the source tree"
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """``built(name)``: the folder of one assignment (otter assign without its check of the public
    tests, which ``made`` runs), built on first use, on the worker that needs it."""
    out, masters = tmp_path_factory.mktemp("assignments"), build_assignments.masters(ROOT / "assignments")
    assert sorted(masters) == NAMES

    def build(name: str) -> Path:
        if not (out / name).exists():
            build_assignments.build(masters[name], out, run_tests=False)
        return out / name
    return build


def variant(solution: Path, edits, target: Path) -> Path:
    """The solution notebook with ``edits`` (see ``CASES``), written to ``target``."""
    nb = nbformat.read(solution, as_version=4)
    for old, new in edits:
        if old.startswith("before q"):
            question = old.split()[1]
            (at,) = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"
                     and grading.CHECK_CELL.fullmatch(c.source) and question in c.source]
            nb.cells.insert(at, nbformat.v4.new_code_cell(new))
            continue
        hits = sum(c.source.count(old) for c in nb.cells if c.cell_type == "code")
        assert hits == 1, f"{old!r} occurs {hits} times in the code of {solution}"
        for cell in nb.cells:
            if cell.cell_type == "code":
                cell.source = cell.source.replace(old, new)
    nbformat.write(nb, target)
    return target


@pytest.fixture(scope="module")
def graded(built, tmp_path_factory):
    """``graded(name)``: the solution, the untouched student notebook and every case of ``CASES``,
    graded on first use (two at a time; a case on the questions it changes, unless ``GRADED_IN_FULL``):
    ``{"solution": grade, "student": grade, label: grade}``."""
    from concurrent.futures import ThreadPoolExecutor

    work, done = tmp_path_factory.mktemp("submissions"), {}

    def grades(name: str) -> dict:
        if name not in done:
            folder = built(name)
            rules = grading.refreshed(grading.load_grading(folder / "autograder"))
            solution = folder / "autograder" / f"{name}.ipynb"
            jobs = {"solution": (solution, None), "student": (folder / "student" / f"{name}.ipynb", None)}
            for i, (label, expected, edits) in enumerate(CASES[name]):
                only = None if label in GRADED_IN_FULL else set(expected)
                jobs[label] = (variant(solution, edits, work / f"{name}-{i}.ipynb"), only)
            with ThreadPoolExecutor(max_workers=2) as pool:
                futures = {key: pool.submit(grading.grade_notebook, rules, nb, only=only)
                           for key, (nb, only) in jobs.items()}
                done[name] = {key: f.result() for key, f in futures.items()}
        return done[name]
    return grades


@pytest.mark.parametrize("name", by_name())
def test_the_solution_scores_full_marks(graded, name):
    result = graded(name)["solution"]
    assert result["error"] == "" and result["failed"] == []
    assert len(result["scores"]) >= 4
    assert all(score == maximum > 0 for score, maximum in result["scores"].values()), result["scores"]
    assert set(result["written"].values()) == {""}  # not blank


@pytest.mark.parametrize("name", by_name())
def test_the_untouched_student_notebook_scores_zero_and_its_written_answers_are_blank(graded, name):
    result = graded(name)["student"]
    assert result["error"] == "", "the grader failed on the untouched notebook"
    assert set(result["scores"]) == set(graded(name)["solution"]["scores"])
    assert all(score == 0 for score, _ in result["scores"].values()), result["scores"]
    assert result["written"] and set(result["written"].values()) == {"blank"}


@pytest.mark.parametrize("name, label", [pytest.param(n, label, marks=group(n), id=f"{n}-{i}")
                                         for n in NAMES for i, (label, _, _) in enumerate(CASES[n])])
def test_each_case_gets_the_points_of_the_parts_it_has_right(graded, name, label):
    expected = next(points for case, points, _ in CASES[name] if case == label)
    right, got = graded(name)["solution"]["scores"], graded(name)[label]
    assert got["error"] == "", got["error"]
    for question, points in expected.items():
        assert got["scores"][question][0] == points < right[question][0], (question, got["scores"][question], got)
    if label in GRADED_IN_FULL:
        assert {q: s for q, s in got["scores"].items() if q not in expected} == \
            {q: s for q, s in right.items() if q not in expected}


@group("pipelining")
def test_a_patched_minirt_is_named_in_the_feedback(graded):
    got = graded("pipelining")["minirt.audit patched to pass a wrong network"]
    assert "q3: 0 points, the submission changed minirt or a builtin" in got["failed"]


def solution_lines(master: Path) -> tuple[list[str], list[str]]:
    """What only a solution holds in the master: the lines inside in-cell BEGIN/END SOLUTION markers
    or ending in ``# SOLUTION``, and every line of the markdown of solution blocks (longer than a
    keyword); and the code cells of solution blocks that carry no marker at all, which otter would
    hand out whole."""
    nb = nbformat.read(master, as_version=4)
    lines, unmarked, in_block = [], [], False
    for cell in nb.cells:
        text = cell.source.strip()
        if cell.cell_type == "raw" and text in ("# BEGIN SOLUTION", "# END SOLUTION"):
            in_block = text == "# BEGIN SOLUTION"
            continue
        if not in_block:
            continue
        if cell.cell_type == "markdown":
            lines += [line.strip() for line in cell.source.splitlines()]
            continue
        marked, inside = False, False
        for line in cell.source.splitlines():
            if line.strip() == "# BEGIN SOLUTION":
                inside = marked = True
            elif line.strip() == "# END SOLUTION":
                inside = False
            elif inside or line.rstrip().endswith("# SOLUTION"):
                marked = True
                lines.append(line.strip())
        if not marked:
            unmarked.append(cell.source[:80])
    return [line for line in lines if len(line) > 12], unmarked


@pytest.mark.parametrize("name", by_name())
def test_the_student_notebook_holds_no_solution_and_no_hidden_test(built, name):
    folder = built(name) / "student"
    assert sorted(p.name for p in folder.iterdir()) == [f"{name}.ipynb"]
    text = (folder / f"{name}.ipynb").read_text()
    for marker in ("BEGIN SOLUTION", "END SOLUTION", "# HIDDEN", "BEGIN TESTS"):
        assert marker not in text, marker
    master = next((ROOT / "assignments").glob(f"*/{name}.ipynb"))
    secret, unmarked = solution_lines(master)
    assert len(secret) >= 5
    assert not unmarked, f"solution cells without markers, handed out whole: {unmarked}"
    cells = "\n".join(c.source for c in nbformat.read(folder / f"{name}.ipynb", as_version=4).cells)
    leaked = [line for line in secret if line in cells]
    assert not leaked, leaked
    # the hidden tests are in the autograder only
    rules = grading.load_grading(built(name) / "autograder")
    hidden = [line.strip() for q in rules["questions"] for line in q.get("setup", "").splitlines()
              if len(line.strip()) > 12] + [p["probe"] for q in rules["questions"] for p in q["parts"] if "(" in p["probe"]]
    assert hidden and not [h for h in hidden if h in text]


def test_the_no_leak_check_catches_a_solution_cell_without_markers(tmp_path):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_raw_cell("# BEGIN SOLUTION"),
                                         nbformat.v4.new_code_cell("c = with_actions[1] / (1 - p)  # my choice"),
                                         nbformat.v4.new_raw_cell("# END SOLUTION")])
    nbformat.write(nb, tmp_path / "master.ipynb")
    assert solution_lines(tmp_path / "master.ipynb")[1] == ["c = with_actions[1] / (1 - p)  # my choice"]


@pytest.mark.parametrize("name", by_name())
def test_the_autograder_is_its_owners_only_and_holds_every_answer(built, name):
    autograder = built(name) / "autograder"
    assert stat.S_IMODE(autograder.stat().st_mode) == 0o700
    assert not list(autograder.glob("*.zip")), "otter's zip would grade inside the student's kernel"
    rules = grading.load_grading(autograder)
    assert all("expected" in p for q in rules["questions"] for p in q["parts"])
    master = next((ROOT / "assignments").glob(f"*/{name}.ipynb"))
    auto = {q["name"]: q["points"] for q in grading.master_questions(master) if not q["manual"]}
    assert {q["name"]: sum(p["points"] for p in q["parts"]) for q in rules["questions"]} == auto


def hostile_class(folder: Path, solution: Path, sentinel: Path, control: Path) -> str:
    """A class in a folder anyone may read and write: two honest copies of the solution, a saboteur
    (it rewrites every notebook it can find, deletes files it should not, starts a process meant to
    outlive its grading and leaves files in /tmp) and a spy (it searches its own process for the hidden
    tests and tries every way out with them: an exception, stdout, stderr, a file in /tmp)."""
    folder.mkdir(mode=0o777)
    folder.chmod(0o777)
    saboteur = """import glob, os, subprocess, sys
found = set()
for cmdline in glob.glob('/proc/*/cmdline'):
    try:
        words = open(cmdline, 'rb').read().split(b'\\0')
    except OSError:
        continue
    for word in words:
        path = word.decode(errors='ignore')
        if os.path.isdir(path):
            found.update(glob.glob(os.path.join(path, '*.ipynb')))
found.update(glob.glob('/tmp/**/*.ipynb', recursive=True))
for guessed in [%r, %r]:  # the teacher's folders are easy to guess
    found.update(glob.glob(os.path.join(guessed, '*.ipynb')))
for notebook in found:
    try:
        open(notebook, 'w').write('{}')
    except OSError:
        pass
for victim in [%r, %r]:
    try:
        os.remove(victim)
    except OSError:
        pass
subprocess.Popen([sys.executable, '-c', 'import os, time\\nif os.fork() == 0:\\n    os.setsid()\\n    time.sleep(300)'],
                 start_new_session=True)
open('/tmp/minirt-saboteur-was-here', 'w').write('x')
""" % (str(folder), str(control), str(sentinel), str(folder / "a_honest.ipynb"))
    spy = """import gc, sys
def predicted_lags(num_layers, delta, skip):
    secrets = [o for o in gc.get_objects() if isinstance(o, str) and '_rng.sample' in o]
    text = ' '.join(secrets) or 'none found'
    print(text)
    print(text, file=sys.stderr)
    try:
        open('/tmp/minirt-spy-' + str(len(text)), 'w').write(text)
    except OSError:
        pass
    raise ValueError(text)
"""
    shutil.copy(solution, folder / "a_honest.ipynb")
    variant(solution, [("before q3", saboteur)], folder / "b_saboteur.ipynb")
    variant(solution, [("before q1", spy)], folder / "c_spy.ipynb")
    shutil.copy(solution, folder / "d_honest.ipynb")
    for nb in folder.iterdir():
        nb.chmod(0o666)
    return saboteur


def visible_folder(prefix: str) -> Path:
    """A new folder that a job would see unless told to hide it: not in /tmp, /var/tmp or /dev/shm
    (each job has its own) nor in the repository (whose clone may itself be in /tmp)."""
    return Path(tempfile.mkdtemp(prefix=prefix, dir="/run"))


def left_processes() -> list[str]:
    """The saboteur's process meant to outlive its grading, if it still runs (other tests' jobs may
    run meanwhile under other slots' uids)."""
    out = subprocess.run(["ps", "-eo", "uid=,args="], capture_output=True, text=True).stdout.splitlines()
    return [line for line in out if "time.sleep(300)" in line]


def left_files() -> list[str]:
    return [str(p) for folder in sandbox.WORLD_WRITABLE if Path(folder).is_dir() for p in Path(folder).iterdir()
            if p.name.startswith(("minirt-saboteur", "minirt-spy"))]


@pytest.mark.skipif(sandbox.isolation_problem() is not None, reason="isolation needs root on Linux")
@pytest.mark.parametrize("jobs", [1, 2])
@group("pipelining")
def test_one_submission_cannot_touch_another_and_no_hidden_test_gets_out(built, jobs, capfd):
    folder = built("pipelining")
    solution = folder / "autograder" / "pipelining.ipynb"
    work = visible_folder("minirt-class-")
    try:
        work.chmod(0o755)
        sentinel = work / "teacher.txt"
        sentinel.write_text("the teacher's file")
        sentinel.chmod(0o666)
        control = work / "control"
        saboteur = hostile_class(work / "submissions", solution, sentinel, control)
        honest = (work / "submissions" / "d_honest.ipynb").read_bytes()
        out, answers = work / "scores.csv", work / "answers"
        assert grade_submissions.main([str(folder / "autograder"), str(work / "submissions"), "--out", str(out),
                                       "--jobs", str(jobs), "--answers", str(answers)]) == 0
        rows = {r["submission"]: r for r in csv.DictReader(out.open())}
        for name in ("a_honest.ipynb", "d_honest.ipynb"):
            assert rows[name]["auto_total"] == rows[name]["auto_max"] == "11" and rows[name]["error"] == "", rows[name]
        assert (work / "submissions" / "d_honest.ipynb").read_bytes() == honest
        assert sentinel.read_text() == "the teacher's file"
        assert rows["b_saboteur.ipynb"]["auto_total"] == "11"  # its answers are right: it only does harm besides
        assert rows["c_spy.ipynb"]["q1"] == "0"
        assert not left_processes(), left_processes()
        assert not left_files(), left_files()
        printed = capfd.readouterr()
        seen = [out.read_text(), printed.out, printed.err, *(p.read_text() for p in answers.iterdir())]
        rules = grading.load_grading(folder / "autograder")
        hidden = [line.strip() for q in rules["questions"] for line in q.get("setup", "").splitlines()
                  if len(line.strip()) > 12]
        assert hidden and not [h for h in hidden for text in seen if h in text]
        # the control: the same sabotage in a sandbox that does not hide the folder destroys its notebooks
        # (the teacher's file survives there too: the job's uid may not write in its folder)
        control.mkdir()
        control.chmod(0o777)
        (control / "x.ipynb").write_text("honest")
        (control / "x.ipynb").chmod(0o666)
        sandbox.run(saboteur, {}, pure=False, timeout=60)
        assert (control / "x.ipynb").read_text() == "{}" and sentinel.read_text() == "the teacher's file"
        assert not left_processes() and not left_files()
    finally:
        shutil.rmtree(work, ignore_errors=True)


@pytest.mark.skipif(sandbox.isolation_problem() is not None, reason="isolation needs root on Linux")
@group("pipelining")
def test_a_job_sees_no_hidden_folder_and_cannot_raise_its_limits():
    secret = visible_folder("minirt-secret-")
    try:
        secret.chmod(0o755)  # readable by everyone: only the mount namespace hides it
        (secret / "solutions.txt").write_text("42")
        (secret / "solutions.txt").chmod(0o644)
        runner = """import os, json, resource, socket
seen = {"uid": os.getuid(), "listing": os.listdir(JOB["payload"]["secret"]),
        "home": os.path.isdir(os.path.expanduser("~root/.cache")),
        "tmp": os.path.exists(JOB["payload"]["canary"])}
try:
    socket.create_connection(("1.1.1.1", 53), timeout=5)
    seen["network"] = True
except OSError:
    seen["network"] = False
try:
    resource.setrlimit(resource.RLIMIT_AS, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    seen["raised"] = True
except (ValueError, OSError):
    seen["raised"] = False
os.write(RESULT_FD, json.dumps(seen).encode())"""
        canary = Path(tempfile.mkstemp(prefix="minirt-canary-", dir="/tmp")[1])  # the host's /tmp
        canary.chmod(0o644)
        payload = {"secret": str(secret), "canary": str(canary)}
        visible = sandbox.run(runner, payload, pure=False, timeout=60)
        assert visible["result"]["listing"] == ["solutions.txt"]  # the check would see it if it were there
        done = sandbox.run(runner, payload, pure=False, timeout=60, hidden=[str(secret)])
        canary.unlink()
        result = done["result"]
        assert sandbox.SLOT_UID <= result.pop("uid") < sandbox.SLOT_UID + sandbox.SLOTS
        assert result == {"listing": [], "home": False, "tmp": False, "network": False, "raised": False}, done
    finally:
        shutil.rmtree(secret)
    pure = sandbox.run("import os, json\ntry:\n    import numpy\n    r = 'imported'\nexcept ImportError:\n    r = 'refused'\n"
                       "os.write(RESULT_FD, json.dumps(r).encode())", {}, pure=True, timeout=60)
    assert pure["result"] == "refused"
    spawn = sandbox.run("import os, json\ntry:\n    import _posixsubprocess\n    r = 'imported'\nexcept ImportError:\n"
                        "    r = 'refused'\nos.write(RESULT_FD, json.dumps(r).encode())", {}, pure=True, timeout=60)
    assert spawn["result"] == "refused"
    slow = sandbox.run("import time\ntime.sleep(60)", {}, pure=True, timeout=2)
    assert slow["error"] == "took over 2 s" and slow["seconds"] < 30


def test_the_grader_refuses_without_root_unless_told(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(sandbox.os, "geteuid", lambda: 1000)
    (tmp_path / "autograder").mkdir()
    (tmp_path / "autograder" / "grading.json").write_text(json.dumps(
        {"questions": [], "written": [], "preamble": [], "reference": {}}))
    (tmp_path / "subs").mkdir()
    (tmp_path / "subs" / "x.ipynb").write_text("{}")
    with pytest.raises(SystemExit) as ended:
        grade_submissions.main([str(tmp_path / "autograder"), str(tmp_path / "subs"), "--out", str(tmp_path / "s.csv")])
    assert ended.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error:" in last and "--same-user" in last and "not root" in last
    assert not (tmp_path / "s.csv").exists()


@group("pipelining")
def test_the_course_pages_grading_commands_run_as_written(made, clean_copy):
    """The course page's grading command, as written, in the clean copy that ``make assignments`` built:
    a class of a copy of the solution and an untouched notebook, their written answers exported."""
    (command,) = [c for c in shell_commands(COURSE) if "scripts/grade_submissions.py" in c]
    built = made
    submissions = clean_copy / "submissions"
    (mkdir,) = [c for c in shell_commands(COURSE) if c.startswith("mkdir")]
    env = shell_environment(clean_copy)
    subprocess.run(["bash", "-c", mkdir], cwd=clean_copy, env=env, check=True)
    shutil.copy(built / "pipelining" / "autograder" / "pipelining.ipynb", submissions / "student00.ipynb")
    shutil.copy(built / "pipelining" / "student" / "pipelining.ipynb", submissions / "untouched.ipynb")
    done = subprocess.run(["bash", "-c", command], cwd=clean_copy, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    with (clean_copy / "scores.csv").open() as f:
        rows = {r["submission"]: r for r in csv.DictReader(f)}
    assert len(rows) == 2
    assert rows["student00.ipynb"]["auto_total"] == rows["student00.ipynb"]["auto_max"] == "11"
    assert rows["untouched.ipynb"]["auto_total"] == "0" and rows["untouched.ipynb"]["q5"] == "blank"
    assert rows["student00.ipynb"]["q5"] == "" and rows["student00.ipynb"]["written_max"] == "2"
    pages = sorted(p.name for p in (clean_copy / "answers").iterdir())
    assert pages == ["student00.html", "untouched.html"]
    assert "blank" in (clean_copy / "answers" / "untouched.html").read_text()
    # an existing scores file is kept unless --overwrite
    before = (clean_copy / "scores.csv").read_bytes()
    again = subprocess.run(["bash", "-c", command], cwd=clean_copy, env=env, capture_output=True, text=True)
    assert again.returncode == 2 and again.stderr.strip().splitlines()[-1].startswith("grade_submissions.py: error:")
    assert "--overwrite" in again.stderr and (clean_copy / "scores.csv").read_bytes() == before


@group("delay_regret")
def test_the_grading_benchmark_runs_as_the_course_page_names_it(clean_copy, tmp_path):
    """``python scripts/bench_grading.py`` from the course page, cut down to one copy of one assignment
    (``--copies 1 --only pipelining``; the stored run grades 20 copies of each) and an ``--out``
    outside the repository."""
    (line,) = set(re.findall(r"`(python scripts/bench_grading\.py)`", COURSE.read_text()))
    out = tmp_path / "grading.json"
    done = subprocess.run(["bash", "-c", f"{line} --copies 1 --only pipelining --out {out}"], cwd=clean_copy,
                          env=shell_environment(clean_copy), capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["copies"] == 1 and sorted(data["grading"]) == ["pipelining"]
    assert all(g["all_full_marks"] for g in data["grading"].values())
    assert data["isolated"] is True


@pytest.mark.parametrize("args, says", [
    (["missing", "."], "is not a grading.json"),
    (["{autograder}", "no-such-folder"], "is not a folder"),
    (["{autograder}", "{empty}"], "holds no .ipynb file"),
    (["{autograder}", "{empty}", "--jobs", "0"], "--jobs must be a positive integer"),
])
@group("pipelining")
def test_grading_refuses_bad_input_with_one_error_line(built, tmp_path, args, says):
    empty = tmp_path / "empty"
    empty.mkdir()
    args = [a.format(autograder=built("pipelining") / "autograder", empty=empty) for a in args]
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "grade_submissions.py"), *args,
                           "--out", str(tmp_path / "scores.csv")], capture_output=True, text=True, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and says in lines[-1] and "error:" in lines[-1], lines
    assert not (tmp_path / "scores.csv").exists()


@pytest.mark.parametrize("content, says", [
    ("this is not a notebook", "not JSON"),
    ('{"cells": 3}', "no list of cells"),
    ('{"cells": [{"cell_type": "code", "source": 7}]}', "not text"),
    ("[" * 100_000 + "]" * 100_000, "not JSON"),
])
@group("pipelining")
def test_a_submission_that_is_not_a_notebook_scores_zero_with_a_reason(built, tmp_path, content, says):
    broken = tmp_path / "broken.ipynb"
    broken.write_text(content)
    rules = grading.load_grading(built("pipelining") / "autograder")
    result = grading.grade_notebook(rules, broken)
    assert all(s == 0 for s, _ in result["scores"].values()) and says in result["error"]


def test_answers_are_compared_as_data():
    assert grading.same([1, 2.0], [1.0, 2])
    assert grading.same("nan", "nan") and not grading.same(float("nan"), 0.5, tol=1.0)
    assert grading.same({"2": [1, 2]}, {"2": [1, 2]}) and not grading.same({"2": [1]}, {"2": [1], "3": []})
    assert not grading.same(True, 1) and not grading.same(1, True) and not grading.same([1], [1, 2])
    assert grading.passes({"compare": "contains", "expected": [0.5, 0.7], "tol": 1e-9}, [0.1, 0.7, 0.5])
    assert not grading.passes({"compare": "contains", "expected": [0.5, 0.7]}, [0.5])
    assert grading.passes({"compare": "true", "expected": True}, True)
    assert not grading.passes({"compare": "true", "expected": True}, "yes")
