"""scripts/grade_submissions.py's bookkeeping, with a stand-in for the grader (no notebook runs here): each row
is on disk as soon as its submission is graded, a grading stopped midway resumes with ``--resume`` to the
file an uninterrupted one writes, and ``--timeout`` reaches every grading. The real grading runs in
tests/test_assignments.py."""
import csv
import json

import pytest

from conftest import script

for _sibling in ("sandbox", "grading"):
    script(_sibling)
grade_submissions = script("grade_submissions")


@pytest.fixture
def class_of_four(tmp_path):
    autograder = tmp_path / "autograder"
    autograder.mkdir()
    (autograder / "grading.json").write_text(json.dumps({
        "questions": [{"name": "q1", "points": 2.0, "parts": []}, {"name": "q2", "points": 1.0, "parts": []}],
        "written": [{"name": "q3", "points": 4.0}], "preamble": [], "reference": {}}))
    folder = tmp_path / "submissions"
    folder.mkdir()
    for name in ("ann", "bob", "cat", "dan"):
        (folder / f"{name}.ipynb").write_text("{}")
    return autograder, folder


def fake_grader(seen, stop_after=None):
    def grade(graded, notebook, timeout=900, **isolation):
        seen.append((notebook.name, timeout))
        if stop_after is not None and len(seen) > stop_after:
            raise KeyboardInterrupt  # the teacher's Ctrl-C, while this one is graded
        points = {"ann": 1.0, "bob": 2.0, "cat": 0.0, "dan": 2.0}[notebook.stem]
        return {"scores": {"q1": (points, 2.0), "q2": (1.0, 1.0)}, "failed": [] if points == 2 else ["q1: a part"],
                "written": {"q3": "blank" if notebook.stem == "cat" else ""}, "error": ""}
    return grade


def rows(path):
    with path.open(newline="") as f:
        return list(csv.reader(f))


def test_rows_are_written_as_graded_and_a_stopped_grading_resumes_to_the_same_file(class_of_four, tmp_path,
                                                                                  monkeypatch):
    autograder, folder = class_of_four
    args = [str(autograder), str(folder), "--jobs", "1", "--timeout", "30", "--same-user"]
    seen = []
    monkeypatch.setattr(grade_submissions, "grade", fake_grader(seen))
    assert grade_submissions.main([*args, "--out", str(tmp_path / "whole.csv")]) == 0
    whole = rows(tmp_path / "whole.csv")
    assert whole[0] == ["submission", "q1", "q2", "q3", "auto_total", "auto_max", "written_max", "error", "feedback"]
    assert [r[0] for r in whole[1:]] == ["ann.ipynb", "bob.ipynb", "cat.ipynb", "dan.ipynb"]
    assert whole[3] == ["cat.ipynb", "0", "1", "blank", "1", "3", "4", "", "q1: a part"]
    assert {t for _, t in seen} == {30.0}

    seen.clear()
    monkeypatch.setattr(grade_submissions, "grade", fake_grader(seen, stop_after=2))
    with pytest.raises(KeyboardInterrupt):
        grade_submissions.main([*args, "--out", str(tmp_path / "cut.csv")])
    assert rows(tmp_path / "cut.csv") == whole[:3]  # the two graded before the stop, whole
    with pytest.raises(SystemExit) as refused:  # neither replaced nor continued unless asked
        grade_submissions.main([*args, "--out", str(tmp_path / "cut.csv")])
    assert refused.value.code == 2
    seen.clear()
    monkeypatch.setattr(grade_submissions, "grade", fake_grader(seen))
    assert grade_submissions.main([*args, "--out", str(tmp_path / "cut.csv"), "--resume"]) == 0
    assert [name for name, _ in seen] == ["cat.ipynb", "dan.ipynb"]
    assert rows(tmp_path / "cut.csv") == whole


@pytest.mark.parametrize("extra, says", [
    (["--timeout", "0"], "--timeout must be a positive number"),
    (["--timeout", "nan"], "--timeout must be a positive number"),
    (["--timeout", "inf"], "--timeout must be a positive number"),
    (["--resume", "--overwrite"], "exclude each other"),
    (["--resume"], "holds other columns"),
])
def test_bad_grading_options_fail_in_one_line(class_of_four, tmp_path, capsys, monkeypatch, extra, says):
    autograder, folder = class_of_four
    out = tmp_path / "scores.csv"
    out.write_text("submission,a,b\nann.ipynb,1,2\n")  # another autograder's scores
    monkeypatch.setattr(grade_submissions, "grade", fake_grader([]))
    with pytest.raises(SystemExit) as ended:
        grade_submissions.main([str(autograder), str(folder), "--out", str(out), "--same-user", *extra])
    assert ended.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("grade_submissions.py: error:") or "error:" in last
    assert says in last
    assert out.read_text() == "submission,a,b\nann.ipynb,1,2\n"  # untouched


def test_a_name_or_answer_that_starts_like_a_formula_stays_text_in_the_scores_csv():
    graded = {"questions": [{"name": "q1", "points": 2}], "written": [{"name": "w1", "points": 1}]}
    result = {"scores": {"q1": (1.0, 2)}, "written": {"w1": "=1+1 is two"}, "error": "", "failed": []}
    row = grade_submissions.score_row('=HYPERLINK("x.invalid","open me").ipynb', graded, result)
    assert row[0] == '\'=HYPERLINK("x.invalid","open me").ipynb' and row[2] == "'=1+1 is two"
    assert [grade_submissions.cell(t) for t in ("+1", "-x", "@a", "plain", "")] == ["'+1", "'-x", "'@a", "plain", ""]
