"""Every exercise of the book has a solution, and every solution's code runs and passes its checks."""
import re
from pathlib import Path

import nbformat
import pytest

# the chapters (numbered); the reproduction report's pages have no exercises
NOTEBOOKS = sorted(p for p in (Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb") if p.name[0].isdigit())
EXERCISE = re.compile(r"^```\{exercise\}[^\n]*\n:label: (\S+)", re.M)
SOLUTION = re.compile(r"^(`{3,})\{solution\} (\S+)\n(.*?)^\1\s*$", re.M | re.S)
CODE = re.compile(r"^```python\n(.*?)^```\s*$", re.M | re.S)


def markdown(path):
    return "\n\n".join(c.source for c in nbformat.read(path, as_version=4).cells if c.cell_type == "markdown")


def solutions():
    for path in NOTEBOOKS:
        for _, label, body in SOLUTION.findall(markdown(path)):
            for k, code in enumerate(CODE.findall(body)):
                yield pytest.param(path, code, id=f"{label}-{k}")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_chapter_has_two_to_four_exercises_each_with_a_solution(path):
    text = markdown(path)
    exercises = EXERCISE.findall(text)
    solved = [label for _, label, _ in SOLUTION.findall(text)]
    assert 2 <= len(exercises) <= 4, exercises
    assert sorted(exercises) == sorted(solved)


def test_labels_are_unique_and_listed_on_the_exercises_page():
    labels = [label for path in NOTEBOOKS for label in EXERCISE.findall(markdown(path))]
    assert len(labels) == len(set(labels))
    page = (NOTEBOOKS[0].parents[1] / "book" / "exercises.md").read_text()
    assert sorted(re.findall(r"\{ref\}`(ex-[^`]+)`", page)) == sorted(labels)


@pytest.mark.parametrize("path,code", list(solutions()))
def test_solution_code_runs(path, code, monkeypatch):
    monkeypatch.chdir(path.parent)
    exec(compile(code, f"{path.name}:solution", "exec"), {"__name__": "__solution__"})
