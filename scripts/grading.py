"""How minirt's course assignments are graded: each question on its own, in a sandbox, against answers
the grader already holds.

An assignment's hidden tests live in ``assignments/<folder>/grading.py`` (``QUESTIONS``: for each
question its parts, each with its points, an expression that probes the answer, and how to compare).
``make assignments`` turns them into ``autograder/grading.json``: the parts, the master's import cell,
the reference solution of every question, and the reference's answer to every probe, computed then
in a fresh process with a pristine minirt (:func:`build_grading`).

Grading a submission (:func:`grade_notebook`) runs, for each question, one sandboxed process
(``sandbox.run``) that executes

1. the master's import cell (not the student's) and, where a question builds on earlier ones, the
   *reference* solution of those (so a wrong question 1 costs question 1 only);
2. the student's cells of that question: every code cell after the previous question's
   ``grader.check`` cell up to this question's (errors are caught cell by cell, as Jupyter's
   "run all" with errors allowed would);
3. the probes, whose values come back as JSON.

The grader compares those values with the reference's; nothing the student's process says is taken
as a verdict, and no text from it reaches the scores. Questions that say *predict* or *derive* run
``pure`` (no minirt, numpy or torch: see ``sandbox``). In the others, a submission that rebinds a
function or class attribute of minirt or a builtin scores 0 on that question.
"""
from __future__ import annotations

import base64
import html
import json
import math
import re
import runpy
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import sandbox  # noqa: E402

MAX_NOTEBOOK_BYTES = 32 * 2**20
MAX_CELLS = 2000
MAX_CELL_CHARS = 200_000
CHECK_CELL = re.compile(r"""\s*grader\.check\(\s*["'](\w+)["']\s*\)\s*""")
ANSWER_PLACEHOLDER = "_Type your answer here, replacing this text._"

# What runs in the job's process after the sandbox is set up. JOB["payload"]: {"trusted": [code],
# "cells": [code], "setup": code, "parts": {id: expression}, "snapshot": bool}.
RUNNER = r'''
import builtins, json, math, numbers, os, sys
_payload, _dumps, _write, _type, _isinstance = JOB["payload"], json.dumps, os.write, type, isinstance
_out = {"cells": [], "parts": {}, "tampered": []}


def _report():
    data = _dumps(_out).encode()
    _write(RESULT_FD, data)
    os._exit(0)


def _run(code, where, ns):
    try:
        exec(compile(code, where, "exec"), ns)
        return ""
    except BaseException as e:  # SystemExit and KeyboardInterrupt too: a cell that stops is a cell that failed
        return _type(e).__name__[:60]


_WATCHED = ("minirt", "builtins")  # torch rebinds some of its own functions as it runs (optimizer hooks)


def _snapshot():
    seen = {}
    package = sys.modules.get("minirt")
    for name in getattr(package, "__all__", ()):  # minirt loads its public names when first used: load them now,
        getattr(package, name, None)              # so that a patch of one is seen as a change
    for name, module in list(sys.modules.items()):
        if module is None or name.split(".")[0] not in _WATCHED:
            continue
        try:
            items = list(vars(module).items())
        except TypeError:
            continue
        for key, value in items:
            if not callable(value) or _isinstance(value, _type(sys)):
                continue
            seen[(name, key)] = (value, getattr(value, "__code__", None))
            if _isinstance(value, type) and (getattr(value, "__module__", "") or "").split(".")[0] in _WATCHED:
                for attr, member in list(vars(value).items()):
                    if callable(member) or _isinstance(member, (classmethod, staticmethod, property)):
                        seen[(name, key, attr)] = (member, getattr(member, "__code__", None))
    return seen


def _changed(before):
    changed = []
    for where, (value, code) in before.items():
        module = sys.modules.get(where[0])
        try:
            now = vars(module).get(where[1]) if module is not None else None
            if len(where) == 3:
                now = vars(now).get(where[2]) if now is not None else None
        except TypeError:
            now = None
        if now is not value or getattr(now, "__code__", None) is not code:
            changed.append(".".join(where))
    return sorted(changed)[:20]


_budget = [200_000]


def _plain(x, depth=0):
    """The answer as JSON data (numbers, strings, lists, dicts); NaN and infinities as strings."""
    _budget[0] -= 1
    if _budget[0] < 0 or depth > 16:
        raise ValueError("the answer is too large")
    t = _type(x)
    if x is None or t is bool or t is str:
        return x if t is not str else x[:10_000]
    module = getattr(t, "__module__", "") or ""
    if module.startswith(("numpy", "torch")) and hasattr(x, "tolist"):
        return _plain(x.tolist(), depth + 1)
    if _isinstance(x, bool):
        return bool(x)
    if _isinstance(x, numbers.Integral):
        return int(x)
    if _isinstance(x, numbers.Real):
        x = float(x)
        return x if math.isfinite(x) else repr(x)
    if _isinstance(x, (list, tuple)):
        return [_plain(v, depth + 1) for v in x]
    if _isinstance(x, (set, frozenset)):
        items = [_plain(v, depth + 1) for v in x]
        try:
            return sorted(items)
        except TypeError:
            return items
    if _isinstance(x, dict):
        out = {}
        for k, v in x.items():
            if _isinstance(k, numbers.Real) and not _isinstance(k, bool) and float(k) == int(k):
                k = str(int(k))
            out[str(k)[:200]] = _plain(v, depth + 1)
        return out
    return "<%s>" % t.__name__[:60]


_ns = {"__name__": "__main__", "display": lambda *args, **kwargs: None}
for _i, _code in enumerate(_payload["trusted"]):
    _error = _run(_code, "<reference %d>" % _i, _ns)
    if _error:
        _out["grader_error"] = "the reference code %d raised %s" % (_i, _error)
        _report()
_before = _snapshot() if _payload["snapshot"] else {}
for _i, _code in enumerate(_payload["cells"]):
    _out["cells"].append(_run(_code, "<cell %d>" % _i, _ns))
_tampered = _changed(_before)


def _rerun_cells(**given):
    """Run the cells under test again, with ``given`` names set first (a probe of code at top level)."""
    _ns.update(given)
    return [_run(code, "<cell %d>" % i, _ns) for i, code in enumerate(_payload["cells"])]


_ns["rerun_cells"] = _rerun_cells
_error = _run(_payload["setup"], "<probes>", _ns)
if _error:
    _out["setup_error"] = _error
for _part, _expression in _payload["parts"].items():
    try:
        _out["parts"][_part] = {"value": _plain(eval(compile(_expression, "<probe>", "eval"), _ns))}
    except BaseException as e:
        _out["parts"][_part] = {"error": _type(e).__name__[:60]}
_out["tampered"] = sorted(set(_tampered) | set(_changed(_before)))[:20]
_report()
'''


# ---------------------------------------------------------------------------------------------------
# reading notebooks (a submission is hostile: its JSON is checked, nothing in it runs here)

def read_cells(path: Path) -> list[dict]:
    """The cells of a notebook file as ``{"cell_type", "source", "outputs"}`` dicts, checked: a file over
    ``MAX_NOTEBOOK_BYTES``, not JSON, or not shaped like a notebook raises ``ValueError`` (the grader
    scores it 0 and says why)."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_NOTEBOOK_BYTES:
        raise ValueError(f"the file is {size / 2**20:.0f} MiB, over the {MAX_NOTEBOOK_BYTES // 2**20} MiB a notebook may be")
    try:
        data = json.loads(path.read_bytes())
    except (ValueError, RecursionError, UnicodeDecodeError):
        raise ValueError("the file is not a notebook (not JSON)") from None
    cells = data.get("cells") if isinstance(data, dict) else None
    if not isinstance(cells, list) or len(cells) > MAX_CELLS:
        raise ValueError("the file is not a notebook (no list of cells, or over 2,000 of them)")
    out = []
    for cell in cells:
        if not isinstance(cell, dict) or cell.get("cell_type") not in ("code", "markdown", "raw"):
            raise ValueError("the file is not a notebook (a cell without a known type)")
        source = cell.get("source", "")
        if isinstance(source, list) and all(isinstance(s, str) for s in source):
            source = "".join(source)
        if not isinstance(source, str) or len(source) > MAX_CELL_CHARS:
            raise ValueError("the file is not a notebook (a cell's source is not text, or over 200,000 characters)")
        outputs = cell.get("outputs", []) if cell["cell_type"] == "code" else []
        out.append({"cell_type": cell["cell_type"], "source": source,
                    "outputs": outputs if isinstance(outputs, list) else []})
    return out


def without_magics(code: str) -> str:
    """A cell's code with IPython's line magics and shell escapes (``%...``, ``!...``) turned into
    ``pass``: the grader runs plain Python."""
    lines = []
    for line in code.splitlines():
        stripped = line.lstrip()
        lines.append(line[: len(line) - len(stripped)] + "pass" if stripped.startswith(("%", "!")) else line)
    return "\n".join(lines)


def question_cells(cells: list[dict], preamble: list[str]) -> dict[str, list[str]]:
    """``{question: [code of its cells]}``: each question's code cells are those after the previous
    ``grader.check`` cell (for the first question: after the notebook's set-up cells, ``preamble``)
    up to its own ``grader.check("qN")`` cell. A question whose check cell is missing is absent."""
    found, current = {}, []
    set_up = {p.strip() for p in preamble}
    for cell in cells:
        if cell["cell_type"] != "code":
            continue
        match = CHECK_CELL.fullmatch(cell["source"])
        if match:
            found.setdefault(match.group(1), current)
            current = []
            continue
        source = cell["source"].strip()
        if not source or source in set_up or "otter.Notebook(" in source:
            continue
        current.append(without_magics(cell["source"]))
    return found


def written_cells(cells: list[dict]) -> list[list[dict]]:
    """The cells of each written (manually graded) question, in order: those between otter's
    ``<!-- BEGIN QUESTION -->`` and ``<!-- END QUESTION -->`` markers."""
    blocks, current = [], None
    for cell in cells:
        text = cell["source"].strip()
        if cell["cell_type"] == "markdown" and text.startswith("<!-- BEGIN QUESTION -->"):
            current = []
            continue
        if cell["cell_type"] == "markdown" and text.startswith("<!-- END QUESTION -->"):
            if current is not None:
                blocks.append(current)
            current = None
            continue
        if current is not None:
            current.append(cell)
    return blocks


# ---------------------------------------------------------------------------------------------------
# the assignment's questions

def master_questions(master: Path) -> list[dict]:
    """The questions of an otter master notebook, in order: ``{"name", "points", "manual"}``, with
    ``points`` the sum of the public and hidden points its ``BEGIN QUESTION`` cell gives."""
    import yaml

    found = []
    for cell in json.loads(Path(master).read_text())["cells"]:
        source = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
        if cell["cell_type"] == "raw" and source.startswith("# BEGIN QUESTION"):
            config = yaml.safe_load(source.split("\n", 1)[1])
            points = config.get("points", 0)
            found.append({"name": config["name"], "manual": bool(config.get("manual", False)),
                          "points": float(sum(points) if isinstance(points, list) else points)})
    return found


def master_preamble(master: Path) -> list[str]:
    """The code cells of a master before its first question (its imports): every graded job runs them."""
    code = []
    for cell in json.loads(Path(master).read_text())["cells"]:
        source = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
        if cell["cell_type"] == "raw" and source.startswith("# BEGIN QUESTION"):
            break
        if cell["cell_type"] == "code":
            code.append(source)
    return code


def load_spec(folder: Path) -> dict:
    """``assignments/<folder>/grading.py``'s ``QUESTIONS`` (the teacher's code: it is run; a student's
    file never is). :func:`build_grading` checks it against the master."""
    return runpy.run_path(str(Path(folder) / "grading.py"))["QUESTIONS"]


def job_payload(question: dict, cells: list[str], preamble: list[str], reference: dict[str, list[str]],
                parts=None) -> dict:
    """What one question's sandboxed process runs: the preamble (unless pure), its ``given`` code, the
    reference code of the questions it builds on (``uses``), the cells under test, then the probes."""
    trusted = [] if question.get("pure") else list(preamble)
    if question.get("given"):
        trusted.append(question["given"])
    for earlier in question.get("uses", ()):
        trusted += reference[earlier]
    parts = question["parts"] if parts is None else parts
    return {"trusted": trusted, "cells": cells, "setup": question.get("setup", ""),
            "parts": {p["id"]: p["probe"] for p in parts}, "snapshot": not question.get("pure")}


def matplotlib_cache() -> dict:
    """matplotlib's font list, for the jobs' fresh config folders (building it costs each job a second)."""
    try:
        import matplotlib

        folder = Path(matplotlib.get_cachedir())
        return {f".matplotlib/{p.name}": p.read_bytes() for p in folder.glob("fontlist-*.json")}
    except Exception:  # no matplotlib, no cache: the job builds its own
        return {}


def run_question(question: dict, payload: dict, *, timeout: float, same_user: bool = False, hidden=()) -> dict:
    return sandbox.run(RUNNER, payload, pure=bool(question.get("pure")), timeout=timeout,
                       same_user=same_user, hidden=hidden, files=matplotlib_cache(),
                       limits=sandbox.Limits(cpu_seconds=int(timeout) + 5), keep_stderr=same_user)


def reference_answers(question: dict, parts: list[dict], preamble: list[str], reference: dict[str, list[str]], *,
                      timeout: float, same_user: bool, hidden=()) -> None:
    """Run the reference solution of ``question`` on ``parts``' probes in a fresh process and store each
    answer as the part's ``expected``; raises if the reference fails a probe."""
    payload = job_payload(question, reference[question["name"]], preamble, reference, parts=parts)
    done = run_question(question, payload, timeout=timeout, same_user=same_user, hidden=hidden)
    result = done["result"] or {}
    if done["error"] or "grader_error" in result or result.get("setup_error") or result.get("tampered"):
        raise RuntimeError(f"the reference solution of {question['name']} could not be probed: "
                           f"{done['error'] or result}\n{done['stderr']}")
    for part in parts:
        got = result["parts"][part["id"]]
        if "error" in got:
            raise RuntimeError(f"the reference solution fails probe {part['id']} ({part['what']}): {got['error']}")
        part["expected"] = got["value"]


def build_grading(master: Path, solution: Path, student: Path, *, same_user: bool | None = None,
                  timeout: float = 1800) -> dict:
    """The ``grading.json`` of one assignment: its questions and parts (from ``grading.py`` beside the
    ``master``), the preamble, the reference cells of every question (from the otter-built ``solution``
    notebook), the reference's answer to every probe, computed now in fresh processes, and what the
    ``student`` notebook hands out in each written question (to tell a blank answer). Raises if the
    spec and the master disagree (names, points) or if the reference fails a probe."""
    master = Path(master)
    spec = load_spec(master.parent)
    questions = master_questions(master)
    auto = [q for q in questions if not q["manual"]]
    if [q["name"] for q in auto] != list(spec):
        raise ValueError(f"{master.parent}/grading.py grades {list(spec)}; the master's graded questions are "
                         f"{[q['name'] for q in auto]}")
    preamble = master_preamble(master)
    reference = question_cells(read_cells(solution), preamble)
    if same_user is None:
        same_user = sandbox.isolation_problem() is not None
    graded = []
    for q in auto:
        question = dict(spec[q["name"]], name=q["name"])
        parts = [dict(p, id=f"{q['name']}.{i}") for i, p in enumerate(question["parts"])]
        total = sum(p["points"] for p in parts)
        if not math.isclose(total, q["points"]):
            raise ValueError(f"{q['name']}: its parts give {total} points, the master {q['points']}")
        question["parts"] = parts
        question["points"] = q["points"]
        reference_answers(question, parts, preamble, reference, timeout=timeout, same_user=same_user)
        graded.append(question)
    written = [{"name": q["name"], "points": q["points"]} for q in questions if q["manual"]]
    blocks = written_cells(read_cells(student))
    handed_out = {w["name"]: [c["source"].strip() for c in (blocks[i] if i < len(blocks) else [])]
                  for i, w in enumerate(written)}
    return {"assignment": master.stem, "questions": graded, "written": written, "preamble": preamble,
            "reference": reference, "handed_out": handed_out, "machine": machine()}


def machine() -> dict:
    """What a training run's numbers depend on: the CPU and its torch kernels, and the versions."""
    from minirt import provenance

    return {"cpu": provenance.cpu(), "versions": provenance.versions()}


# ---------------------------------------------------------------------------------------------------
# comparing

def same(got, expected, tol: float = 0.0) -> bool:
    """Whether the JSON answer ``got`` equals ``expected``: numbers within ``tol`` (ints and floats
    alike), everything else exactly, lists in order, dicts by key."""
    if expected is None or isinstance(expected, bool):
        return got is expected
    if isinstance(expected, (int, float)):
        return (isinstance(got, (int, float)) and not isinstance(got, bool) and math.isfinite(got)
                and abs(got - expected) <= tol)
    if isinstance(expected, str):
        return got == expected
    if isinstance(expected, list):
        return (isinstance(got, list) and len(got) == len(expected)
                and all(same(g, e, tol) for g, e in zip(got, expected)))
    if isinstance(expected, dict):
        return (isinstance(got, dict) and set(got) == set(expected)
                and all(same(got[k], e, tol) for k, e in expected.items()))
    return False


def passes(part: dict, got) -> bool:
    """Whether a probe's value earns the part's points. ``compare``: ``"equal"`` (the default: the
    reference's value, within ``tol``), ``"contains"`` (a list holding each item of the reference's
    list, within ``tol``; for what a figure plots) or ``"true"`` (the probe itself checks a property
    the reference's answer does not fix, such as a non-empty axis label)."""
    how, tol = part.get("compare", "equal"), float(part.get("tol", 0.0))
    if how == "true":
        return got is True
    if how == "contains":
        return isinstance(got, list) and len(got) <= 100_000 and all(
            any(same(g, e, tol) for g in got) for e in part["expected"])
    return same(got, part["expected"], tol)


# ---------------------------------------------------------------------------------------------------
# grading

def refreshed(grading: dict, *, timeout: float = 1800, same_user: bool = False, hidden=()) -> dict:
    """``grading`` with the reference's answers recomputed on this machine for the parts marked
    ``machine`` (what depends on the CPU's kernels, such as a training run's return), unless it was
    built on a machine with the same CPU kernels and versions."""
    grading = json.loads(json.dumps(grading))
    if grading.get("machine") == machine():
        return grading
    for question in grading["questions"]:
        parts = [p for p in question["parts"] if p.get("machine")]
        if not parts:
            continue
        reference_answers(question, parts, grading["preamble"], grading["reference"], timeout=timeout,
                          same_user=same_user, hidden=hidden)
    return grading


def grade_notebook(grading: dict, notebook: Path, *, timeout: float = 900, same_user: bool = False,
                   hidden=(), only=None) -> dict:
    """Grade one submission: ``{"scores": {question: (points, max)}, "failed": [what of each part
    missed], "written": {question: "" or "blank"}, "error": why it could not be graded, or ""}``.
    ``timeout``: the seconds all its questions may take together; ``only``: grade these questions only
    (the others score 0, unsaid)."""
    maximum = {q["name"]: q["points"] for q in grading["questions"]}
    zero = {"scores": {q: (0.0, m) for q, m in maximum.items()}, "failed": [],
            "written": {w["name"]: "" for w in grading["written"]}, "error": ""}
    try:
        cells = read_cells(notebook)
    except (ValueError, OSError) as e:
        return dict(zero, error=str(e))
    ours = question_cells(cells, grading["preamble"])
    scores, failed, errors = {}, [], []
    deadline = time.monotonic() + timeout
    for question in grading["questions"]:
        name = question["name"]
        if only is not None and name not in only:
            scores[name] = (0.0, question["points"])
            continue
        if name not in ours:
            scores[name] = (0.0, question["points"])
            failed.append(f"{name}: no grader.check(\"{name}\") cell, so no answer was found")
            continue
        left = deadline - time.monotonic()
        if left <= 0:
            scores[name] = (0.0, question["points"])
            errors.append(f"{name}: not graded, the {timeout:.0f} s were spent")
            continue
        payload = job_payload(question, ours[name], grading["preamble"], grading["reference"])
        done = run_question(question, payload, timeout=left, same_user=same_user, hidden=hidden)
        result = done["result"] if isinstance(done["result"], dict) else {}
        parts = result.get("parts") if isinstance(result.get("parts"), dict) else {}
        tampered = result.get("tampered")
        points = 0.0
        if done["error"]:
            errors.append(f"{name}: its process {done['error']}")
        elif tampered:
            failed.append(f"{name}: 0 points, the submission changed minirt or a builtin")
        else:
            for part in question["parts"]:
                got = parts.get(part["id"])
                if isinstance(got, dict) and "value" in got and passes(part, got["value"]):
                    points += part["points"]
                else:
                    failed.append(f"{name}: {part['what']}")
        scores[name] = (points, question["points"])
    written = {}
    blocks = written_cells(cells)
    for i, w in enumerate(grading["written"]):
        block = blocks[i] if i < len(blocks) else []
        written[w["name"]] = "blank" if is_blank(block, grading, i) else ""
    return {"scores": scores, "failed": failed, "written": written, "error": "; ".join(errors)}


def is_blank(block: list[dict], grading: dict, i: int) -> bool:
    """Whether a written answer's cells hold nothing but the placeholder and the handed-out code."""
    handed_out = set(grading.get("handed_out", {}).get(grading["written"][i]["name"], []))
    for cell in block:
        text = cell["source"].strip()
        if text and text != ANSWER_PLACEHOLDER and text not in handed_out:
            return False
    return True


def answers_html(grading: dict, notebook: Path) -> str:
    """One page with a submission's written answers, for the person who grades them: each question's
    points, then its cells as text (the prompt and the handed-out code marked as such; nothing of the
    submission is run or rendered as HTML) and the PNG figures its code cells stored."""
    name = html.escape(Path(notebook).name)
    page = [f"<!doctype html><meta charset='utf-8'><title>{name}</title>",
            "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}pre{white-space:pre-wrap;"
            "background:#f6f6f6;padding:.5em}img{max-width:100%}</style>", f"<h1>{name}</h1>"]
    try:
        blocks = written_cells(read_cells(notebook))
    except (ValueError, OSError) as e:
        return "\n".join([*page, f"<p>Not readable: {html.escape(str(e))}</p>"])
    for i, w in enumerate(grading["written"]):
        page.append(f"<h2>{html.escape(w['name'])} ({w['points']:g} points)</h2>")
        block = blocks[i] if i < len(blocks) else []
        handed_out = set(grading.get("handed_out", {}).get(w["name"], []))
        if not block:
            page.append("<p><em>no cells between this question's markers</em></p>")
        elif is_blank(block, grading, i):
            page.append("<p><strong>blank: nothing but what was handed out</strong></p>")
        for cell in block:
            mine = cell["source"].strip() not in handed_out
            page.append(("" if mine else "<p><em>as handed out:</em></p>") + f"<pre>{html.escape(cell['source'])}</pre>")
            for output in cell["outputs"][:20]:
                data = output.get("data") if isinstance(output, dict) else None
                png = data.get("image/png") if isinstance(data, dict) else None
                if isinstance(png, list):
                    png = "".join(p for p in png if isinstance(p, str))
                if isinstance(png, str) and len(png) < 8 * 2**20:
                    try:
                        raw = base64.b64decode(png, validate=False)
                    except ValueError:
                        continue
                    if raw.startswith(b"\x89PNG\r\n\x1a\n"):
                        page.append(f"<img alt='figure' src='data:image/png;base64,{base64.b64encode(raw).decode()}'>")
    return "\n".join(page)


def load_grading(path: Path) -> dict:
    """An autograder's ``grading.json`` (``path`` the file or the folder that holds it)."""
    path = Path(path)
    if path.is_dir():
        path = path / "grading.json"
    if not path.is_file():
        raise ValueError(f"{path} is not a grading.json (build it with make assignments)")
    try:
        grading = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"{path} is not a grading.json (not JSON)") from None
    if not isinstance(grading, dict) or not {"questions", "written", "preamble", "reference"} <= set(grading):
        raise ValueError(f"{path} is not a grading.json (build it with make assignments)")
    return grading
