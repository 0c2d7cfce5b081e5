"""Small fixes for the book build (a local Sphinx extension, loaded from _config.yml).

- sphinx-thebe registers its inline configuration script through the registry and the builder,
  so with Sphinx 7 every page carries it twice, and the second ``const`` declaration is a
  JavaScript error. Drop repeated scripts from each page.
- The repository's address lives in ``_config.yml`` (``repository.url``) only: pages write
  ``@REPOSITORY@`` (code blocks included), and the build puts the address in.
- Two editions from one source: a page may hold ``<!-- edition: full -->`` ... ``<!-- edition:
  student -->`` ... ``<!-- edition: end -->``; the build keeps the part of its edition (the student
  edition is the one with sphinx-exercise's ``hide_solutions``).
- ``grading-benchmark``: the stored grading benchmark (``results/assignment_grading.json``) as a
  table with its provenance under it, read when the book is built (a page of prose cannot compute).
- ``assignment-questions``: every question of the course assignments with its points and how it is
  graded, read from the masters and their ``grading.py`` when the book is built.
"""
import json
import re
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive

ROOT = Path(__file__).resolve().parents[2]

PLACEHOLDER = "@REPOSITORY@"


def _repository(app, docname, source):
    url = app.config.html_theme_options.get("repository_url", "")
    if source and PLACEHOLDER in source[0]:
        if not url:
            raise ValueError(f"{docname} uses {PLACEHOLDER} but _config.yml names no repository.url")
        source[0] = source[0].replace(PLACEHOLDER, url)


EDITION = re.compile(r"<!-- edition: full -->\n(.*?)<!-- edition: student -->\n(.*?)<!-- edition: end -->\n?", re.S)


def _edition(app, docname, source):
    if source and "<!-- edition:" in source[0]:
        student = bool(app.config.hide_solutions)
        text = EDITION.sub(lambda m: m.group(2 if student else 1), source[0])
        if "<!-- edition:" in text:
            raise ValueError(f"{docname}: an edition block must read <!-- edition: full --> ... "
                             "<!-- edition: student --> ... <!-- edition: end -->")
        source[0] = text


def _dedupe_scripts(app, pagename, templatename, context, doctree):
    seen, unique = set(), []
    for script in context.get("script_files", []):
        # the same script arrives once with filename None and once with "": compare what it runs
        key = (getattr(script, "filename", None) or "", tuple(sorted(getattr(script, "attributes", {}).items())))
        if key not in seen:
            seen.add(key)
            unique.append(script)
    context["script_files"] = unique


def _table(header, rows, numeric=()):
    """A docutils table node: ``header`` (strings), ``rows`` (lists of strings); the columns whose
    index is in ``numeric`` are right-aligned."""
    table = nodes.table(classes=["minirt-table"])
    group = nodes.tgroup(cols=len(header))
    table += group
    group.extend(nodes.colspec(colwidth=1) for _ in header)

    def row(cells, head=False):
        line = nodes.row()
        for k, text in enumerate(cells):
            entry = nodes.entry(classes=["text-right"] if k in numeric and not head else [])
            entry += nodes.paragraph(text=text)
            line += entry
        return line

    thead, tbody = nodes.thead(), nodes.tbody()
    thead += row(header, head=True)
    tbody.extend(row(r) for r in rows)
    group += thead
    group += tbody
    return table


class GradingBenchmark(Directive):
    """The grading benchmark of ``results/assignment_grading.json`` (written by
    ``scripts/bench_grading.py``): one row per assignment, then where the numbers came from."""

    def run(self):
        path = ROOT / "results" / "assignment_grading.json"
        data = json.loads(path.read_text())
        rows = [[name, str(data["copies"]), f"{g['seconds']:.0f}", f"{g['seconds_per_submission']:.1f}",
                 "yes" if g["all_full_marks"] else "no"] for name, g in data["grading"].items()]
        table = _table(["assignment", "copies graded", "seconds", "seconds per copy", "every copy full marks"],
                       rows, numeric=(1, 2, 3))
        where = nodes.paragraph(text=(
            f"{data['jobs']} gradings at a time, {'isolated' if data.get('isolated') else 'not isolated'}, on a "
            f"{data['cpu_count']}-core {data['cpu']}, minirt "
            f"{data['minirt_commit'][:7]}, torch {data['versions']['torch']}; {data['wall_time_s']:.0f} s in all; "
            f"command: python {data['command']}."))
        return [table, where]


class AssignmentQuestions(Directive):
    """Each assignment's questions (``assignments/*/``: the master's ``BEGIN QUESTION`` cells and the
    hidden tests of ``grading.py``): points, parts, and how each is graded."""

    def run(self):
        import runpy
        import sys

        sys.path.insert(0, str(ROOT / "scripts"))
        import grading

        rows = []
        for master in sorted((ROOT / "assignments").glob("*/*.ipynb")):
            spec = runpy.run_path(str(master.parent / "grading.py"))["QUESTIONS"]
            for q in grading.master_questions(master):
                if q["manual"]:
                    how = "written answer, graded by hand"
                else:
                    parts = spec[q["name"]]["parts"]
                    how = f"hidden tests, {len(parts)} part{'s' if len(parts) > 1 else ''} (" + ", ".join(
                        f"{p['points']:g}" for p in parts) + " points)"
                    if spec[q["name"]].get("pure"):
                        how += "; runs without minirt, numpy or torch"
                    if spec[q["name"]].get("uses"):
                        how += "; on the reference's " + ", ".join(spec[q["name"]]["uses"])
                rows.append([master.stem, q["name"], f"{q['points']:g}", how])
        return [_table(["assignment", "question", "points", "graded by"], rows, numeric=(2,))]


def setup(app):
    app.add_directive("grading-benchmark", GradingBenchmark)
    app.add_directive("assignment-questions", AssignmentQuestions)
    app.connect("html-page-context", _dedupe_scripts, priority=900)
    app.connect("source-read", _repository)
    app.connect("source-read", _edition)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
