"""The course assignments grade themselves: built by otter assign from the masters in assignments/,
the reference solution scores full marks, the untouched student notebook scores zero without
crashing the grader, a plausible wrong answer loses the points of its question only, the student
notebooks hold no solution and no hidden test, and the course page's commands (``make assignments``,
the grading of a class, ``otter run`` on one notebook, the grading benchmark) run as written on a clean
copy of the repository."""
import csv
import json
import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import build_assignments  # noqa: E402
import grade_submissions  # noqa: E402
from conftest import shell_commands, shell_environment  # noqa: E402

# Plausible mistakes, each wrong in one question: (question, text of the solution, replaced by).
WRONG = {
    "pipelining": [
        # the vanilla lag where the skip lags are asked
        ("q1", "return [depth * delta for depth in range(1, num_layers + 1)]", "return [num_layers * delta]"),
        # one layer short
        ("q2", "for depth in range(1, num_layers + 1)}", "for depth in range(1, num_layers)}"),
        # no prediction at all: the library's answer, which the grader switches off
        ("q2", 'if skip == "none":\n        return {num_layers * delta: (num_layers,)}',
         "return minirt.PipelineDAG(num_layers, skip=skip, delta=delta).path_depths()"),
    ],
    "delay_regret": [
        ("q2", "return max(wind, 1 - wind)", "return min(wind, 1 - wind)"),
        # no derivation: the library's function, even under another name
        ("q2", "return max(wind, 1 - wind)",
         "from minirt.regret import p_minimax as pm\n    return pm(windy_ring(num_cells, wind))"),
        # off-by-one delay: entry d holds the regret at delay d + 1
        ("q3", "for d in range(max_delay + 1)]", "for d in range(1, max_delay + 2)]"),
    ],
    "learning_under_delay": [
        # the standard deviation with n in the denominator
        ("q3", "xs.std(ddof=1)", "xs.std()"),
        # the vanilla actor's freshest input used for both
        ("q4", 'regret.age_distribution(3, "1", skip)', 'regret.age_distribution(3, "1", "none")'),
    ],
}
NAMES = sorted(WRONG)


COURSE = ROOT / "book" / "course.md"


def group(name: str):
    """The xdist group of an assignment's tests (``make unit`` runs ``--dist loadgroup``): the three
    assignments' gradings run on both workers, each assignment's on one."""
    return pytest.mark.xdist_group(f"assignment-{name}")


def by_name(names=NAMES):
    return [pytest.param(n, marks=group(n)) for n in names]


@pytest.fixture(scope="module")
def made(clean_copy):
    """The course page's ``make assignments``, run as written on a clean copy of the repository (otter
    assign also runs each test against the reference solutions, and stops on a failure)."""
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
    """``built(name)``: the folder of one assignment built by otter assign (without its check of the
    solutions, which ``made`` runs), built on first use, on the worker that needs it."""
    out, masters = tmp_path_factory.mktemp("assignments"), build_assignments.masters(ROOT / "assignments")
    assert sorted(masters) == NAMES

    def build(name: str) -> Path:
        if not (out / name).exists():
            build_assignments.build(masters[name], out, run_tests=False)
        return out / name
    return build


def wrong_notebook(solution: Path, old: str, new: str, target: Path) -> Path:
    nb = nbformat.read(solution, as_version=4)
    hits = 0
    for cell in nb.cells:
        if cell.cell_type == "code" and old in cell.source:
            hits += cell.source.count(old)
            cell.source = cell.source.replace(old, new)
    assert hits == 1, f"{old!r} occurs {hits} times in the code of {solution}"
    nbformat.write(nb, target)
    return target


@pytest.fixture(scope="module")
def graded(built, tmp_path_factory):
    """``graded(name)``: every notebook of one assignment to grade (the solution, the untouched student
    notebook, each wrong answer), graded two at a time on first use: ``{kind: grade}``."""
    work, done = tmp_path_factory.mktemp("submissions"), {}

    def grades(name: str) -> dict:
        if name not in done:
            folder = built(name)
            solution = folder / "autograder" / f"{name}.ipynb"
            jobs = {"solution": solution, "student": folder / "student" / f"{name}.ipynb"}
            for i, (question, old, new) in enumerate(WRONG[name]):
                jobs[i] = wrong_notebook(solution, old, new, work / f"{name}-wrong{i}-{question}.ipynb")
            with ThreadPoolExecutor(max_workers=2) as pool:
                futures = {key: pool.submit(grade_submissions.grade, folder / "autograder" / "autograder.zip", nb)
                           for key, nb in jobs.items()}
                done[name] = {key: f.result() for key, f in futures.items()}
        return done[name]
    return grades


@pytest.mark.parametrize("name", by_name())
def test_the_solution_scores_full_marks(graded, name):
    result = graded(name)["solution"]
    assert result["error"] == ""
    assert len(result["scores"]) >= 4
    assert all(score == maximum > 0 for score, maximum in result["scores"].values()), result["scores"]


@pytest.mark.parametrize("name", by_name())
def test_the_untouched_student_notebook_scores_zero(graded, name):
    result = graded(name)["student"]
    assert result["error"] == "", "the grader crashed on the untouched notebook"
    assert set(result["scores"]) == set(graded(name)["solution"]["scores"])
    assert all(score == 0 for score, _ in result["scores"].values()), result["scores"]


@pytest.mark.parametrize("name, i", [pytest.param(n, i, marks=group(n), id=f"{n}-{q}-{i}")
                                     for n in NAMES for i, (q, _, _) in enumerate(WRONG[n])])
def test_a_wrong_answer_loses_the_points_of_its_question_only(graded, name, i):
    question = WRONG[name][i][0]
    right, wrong = graded(name)["solution"]["scores"], graded(name)[i]["scores"]
    assert graded(name)[i]["error"] == ""
    assert wrong[question][0] == 0 < right[question][0], (question, wrong[question])
    assert {q: s for q, s in wrong.items() if q != question} == {q: s for q, s in right.items() if q != question}


def solution_lines(master: Path) -> list[str]:
    """The lines of the master that only a solution holds (inside BEGIN/END SOLUTION, in cells of
    solution blocks, and markdown solutions), longer than a keyword."""
    nb = nbformat.read(master, as_version=4)
    lines, in_block = [], False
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
        inside = False
        for line in cell.source.splitlines():
            if line.strip() == "# BEGIN SOLUTION":
                inside = True
            elif line.strip() == "# END SOLUTION":
                inside = False
            elif inside or line.rstrip().endswith("# SOLUTION"):
                lines.append(line.strip())
    return [line for line in lines if len(line) > 12]


@pytest.mark.parametrize("name", by_name())
def test_the_student_notebook_holds_no_solution_and_no_hidden_test(built, name):
    folder = built(name) / "student"
    assert sorted(p.name for p in folder.iterdir()) == [f"{name}.ipynb"]
    text = (folder / f"{name}.ipynb").read_text()
    for marker in ("BEGIN SOLUTION", "END SOLUTION", "# HIDDEN", "_check_q", "BEGIN TESTS"):
        assert marker not in text, marker
    master = next((ROOT / "assignments").glob(f"*/{name}.ipynb"))
    secret = solution_lines(master)
    assert len(secret) >= 5
    cells = "\n".join(c.source for c in nbformat.read(folder / f"{name}.ipynb", as_version=4).cells)
    leaked = [line for line in secret if line in cells]
    assert not leaked, leaked
    # the public tests ride in the notebook's metadata: none of them is hidden
    tests = json.loads(text)["metadata"].get("otter", {}).get("tests", {})
    assert tests, "no public tests in the student notebook"
    for question, test in tests.items():
        cases = [case for suite in test["suites"] for case in suite["cases"]]
        assert cases and all(not case["hidden"] for case in cases), question


@pytest.mark.parametrize("name", by_name())
def test_the_autograder_holds_the_hidden_tests(built, name):
    import zipfile

    with zipfile.ZipFile(built(name) / "autograder" / "autograder.zip") as z:
        tests = [n for n in z.namelist() if re.fullmatch(r"tests/q\d+\.py", n)]
        assert any("'hidden': True" in z.read(n).decode() for n in tests)


@group("pipelining")
def test_the_course_pages_grading_commands_run_as_written(made, clean_copy, tmp_path):
    """The course page's grading command, as written, in the clean copy that ``make assignments`` built:
    a class of a copy of the solution and an untouched notebook; then ``otter run -a
    autograder.zip submission.ipynb`` on one of them, as the page gives it. (A class of twenty is the
    benchmark, ``results/assignment_grading.json``.)"""
    (command,) = [c for c in shell_commands(COURSE) if c.startswith("python scripts/grade_submissions.py")]
    built = made
    solution = built / "pipelining" / "autograder" / "pipelining.ipynb"
    submissions = clean_copy / "submissions"
    submissions.mkdir()
    shutil.copy(solution, submissions / "student00.ipynb")
    shutil.copy(built / "pipelining" / "student" / "pipelining.ipynb", submissions / "untouched.ipynb")
    env = shell_environment(clean_copy)
    done = subprocess.run(["bash", "-c", command], cwd=clean_copy, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    with (clean_copy / "scores.csv").open() as f:
        rows = {r["submission"]: r for r in csv.DictReader(f)}
    assert len(rows) == 2
    for name, row in rows.items():
        full = float(row["total"]) == float(row["max_total"]) > 0
        assert row["error"] == "" and full == ("untouched" not in name), (name, row)
    # an existing scores file is kept unless --overwrite
    before = (clean_copy / "scores.csv").read_bytes()
    again = subprocess.run(["bash", "-c", command], cwd=clean_copy, env=env, capture_output=True, text=True)
    assert again.returncode == 2 and again.stderr.strip().splitlines()[-1].startswith("grade_submissions.py: error:")
    assert "--overwrite" in again.stderr and (clean_copy / "scores.csv").read_bytes() == before
    # one notebook, as the page says: otter run -a autograder.zip submission.ipynb
    (line,) = re.findall(r"`(otter run -a autograder\.zip submission\.ipynb)`", COURSE.read_text())
    shutil.copy(built / "pipelining" / "autograder" / "autograder.zip", tmp_path / "autograder.zip")
    shutil.copy(solution, tmp_path / "submission.ipynb")
    single = subprocess.run(["bash", "-c", line], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert single.returncode == 0, single.stderr[-2000:]
    tests = json.loads((tmp_path / "results.json").read_text())["tests"]
    graded = [t for t in tests if t.get("max_score") is not None and t["name"] != "Public Tests"]
    assert graded and all(t["score"] == t["max_score"] for t in graded), graded


@group("delay_regret")  # beside the smaller gradings: the pipelining group runs make assignments
def test_the_grading_benchmark_runs_as_the_course_page_names_it(clean_copy, tmp_path):
    """``python scripts/bench_grading.py`` from the course page, cut down to one copy of one assignment
    (``--copies 1 --only pipelining``; the stored run grades 20 copies of each: minutes) and an ``--out``
    outside the repository."""
    (line,) = set(re.findall(r"`(python scripts/bench_grading\.py)`", COURSE.read_text()))
    out = tmp_path / "grading.json"
    done = subprocess.run(["bash", "-c", f"{line} --copies 1 --only pipelining --out {out}"], cwd=clean_copy,
                          env=shell_environment(clean_copy), capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    data = json.loads(out.read_text())
    assert data["copies"] == 1 and sorted(data["grading"]) == ["pipelining"]
    assert all(g["all_full_marks"] for g in data["grading"].values())


@pytest.mark.parametrize("args, says", [
    (["missing.zip", "."], "is not a .zip file"),
    (["{zip}", "no-such-folder"], "is not a folder"),
    (["{zip}", "{empty}"], "holds no .ipynb file"),
    (["{zip}", "{empty}", "--jobs", "0"], "--jobs must be a positive integer"),
])
@group("pipelining")
def test_grading_refuses_bad_input_with_one_error_line(built, tmp_path, args, says):
    empty = tmp_path / "empty"
    empty.mkdir()
    zip_path = built("pipelining") / "autograder" / "autograder.zip"
    args = [a.format(zip=zip_path, empty=empty) for a in args]
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "grade_submissions.py"), *args,
                           "--out", str(tmp_path / "scores.csv")], capture_output=True, text=True, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and says in lines[-1] and "error:" in lines[-1]
    assert not (tmp_path / "scores.csv").exists()


@group("pipelining")
def test_a_submission_that_is_not_a_notebook_scores_zero_with_a_reason(built, tmp_path):
    broken = tmp_path / "broken.ipynb"
    broken.write_text("this is not a notebook")
    result = grade_submissions.grade(built("pipelining") / "autograder" / "autograder.zip", broken)
    assert result["scores"] == {} and result["error"]


def test_each_grading_runs_openblas_on_one_thread_unless_told(monkeypatch):
    # several gradings at once, each with a BLAS thread per core, made the regret answers slow
    seen = []

    def fake_run(command, **kwargs):
        seen.append(kwargs["env"].get("OPENBLAS_NUM_THREADS"))
        return subprocess.CompletedProcess(command, 1, "", "otter is not run here")

    monkeypatch.setattr(grade_submissions.subprocess, "run", fake_run)
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    assert "otter is not run here" in grade_submissions.grade(Path("a.zip"), Path("b.ipynb"))["error"]
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    grade_submissions.grade(Path("a.zip"), Path("b.ipynb"))
    assert seen == ["1", "3"]
