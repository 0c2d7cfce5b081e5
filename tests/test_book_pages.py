"""The book's pages hold what they promise: the learner's chapters are in the table of contents in order,
the reproduction report keeps every table the experiments chapters showed before they were split
(listed by the functions that make them), and chapter 6's findings come from minirt.compare."""
import json
import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
REPORT = ("notebooks/report_training", "notebooks/report_ablations")
# every function whose table chapters 5 and 6 showed before the split (at commit 45645de)
REPORT_TABLES = ("compare.claim_table", "compare.disagreement_table", "compare.exact_table", "compare.leaders_table",
                 "compare.paper_rows_table", "compare.verdict_count_table", "compare.verdict_table",
                 "results.comparison_table", "results.seed_table", "results.overview", "greedy_table", "Table")


def code(page: str) -> str:
    cells = json.loads((ROOT / f"{page}.ipynb").read_text())["cells"]
    return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")


def toc_files() -> dict[str, list[str]]:
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text())
    return {part["caption"]: [c["file"] for c in part["chapters"]] for part in toc["parts"]}


def test_the_chapters_are_numbered_in_the_order_of_the_table_of_contents_and_the_report_comes_last():
    parts = toc_files()
    chapters = [f for files in parts.values() for f in files if re.fullmatch(r"notebooks/\d+_\w+", f)]
    numbers = [int(f.split("/")[1].split("_")[0]) for f in chapters]
    assert numbers == list(range(1, len(numbers) + 1))
    assert sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9]*.ipynb")) == [f.split("/")[1] for f in chapters]
    assert list(parts)[-1] == "Reproduction report" and parts["Reproduction report"] == list(REPORT)


def test_the_report_keeps_every_table_the_experiments_chapters_showed():
    """Each table of the old chapters 5 and 6 is on a report page, but for the toy's zeroing of a path
    (``greedy_table``), which teaches and stays in chapter 7."""
    report = "\n".join(code(page) for page in REPORT)
    missing = [name for name in REPORT_TABLES if name != "greedy_table" and not re.search(rf"\b{re.escape(name)}\(", report)]
    assert not missing, missing
    assert "greedy_table(" in code("notebooks/07_theory_and_learning")


def test_the_findings_chapter_reads_its_table_from_compare():
    text = code("notebooks/06_findings")
    assert "compare.findings_table(VERDICTS)" in text and "compare.sweep_verdicts(stored)" in text


def test_every_dag_drawing_of_the_book_shows_its_legend():
    """A DAG drawn by ``.draw()`` carries its legend (``plotting.DAG_MARKS``) unless it is drawn with
    ``legend=False``, and then its cell draws the figure's one legend (``dag_legend``): checked on every
    code cell of every page (the drawing itself is tested in test_plotting)."""
    pages = sorted((ROOT / "notebooks").glob("*.ipynb"))
    drawn = 0
    for path in pages:
        for cell in json.loads(path.read_text())["cells"]:
            text = "".join(cell["source"])
            if cell["cell_type"] != "code" or not re.search(r"\.draw\(", text):
                continue
            drawn += 1
            assert "legend=False" not in text or "dag_legend(" in text, (path.name, text[:200])
    assert drawn >= 5  # chapters 1 and 4 draw DAGs
