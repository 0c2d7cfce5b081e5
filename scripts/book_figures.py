"""Draw the figures of the book's prose pages (``book/figures/``), which have no notebook to draw them, and
the preface's table of reading times (``reading_times.md``, counted from the chapters).

``make book`` runs this before it builds, so a figure is made from the installed minirt every time and
never stored stale; the folder is not committed. Usage: ``python scripts/book_figures.py [OUT_DIR]``.
"""

import json
import math
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "minirt"  # the SVG's element ids from a fixed salt, not at random
import matplotlib.pyplot as plt  # noqa: E402

import minirt  # noqa: E402
from minirt.plotting import dag_legend, style  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def pipeline_figure():
    """The preface's picture: three layers computed one after another (sequential), then as a
    pipeline (parallel), one env step per layer (δ = 1)."""
    with style():
        fig, axes = plt.subplots(2, 1, figsize=(6.8, 6.2), layout="constrained")
        for ax, mode in zip(axes, ("sequential", "parallel")):
            dag = minirt.PipelineDAG(3, mode=mode)
            every = 1 / dag.actions_per_step  # env steps between two actions
            acts = "an action at every step" if every == 1 else f"an action every {every} steps"
            dag.draw(ax, legend=False, title=f"{mode}: {acts}, each on an observation "
                                             f"{min(dag.observation_lags())} steps old")
        dag_legend(fig)
    return fig


WORDS_PER_MINUTE = 150  # technical prose with formulas read for understanding, slower than a novel's 250


def reading_times(notebooks: Path = ROOT / "notebooks") -> str:
    """The preface's table of reading times: each chapter's prose (its markdown cells, exercises included;
    a formula counts as one word) at :data:`WORDS_PER_MINUTE`, rounded up to 5 minutes. Running a
    chapter, and its exercises, takes longer."""
    lines = ["| chapter | words of prose | reading time |", "|---|---|---|"]
    for path in sorted(notebooks.glob("[0-9]*.ipynb")):
        cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "markdown"]
        text = "\n".join("".join(c["source"]) for c in cells)
        title = re.search(r"^# (.+)$", text, re.M).group(1)
        words = len(re.sub(r"\$\$.*?\$\$|\$[^$]*\$", " formula ", text, flags=re.S).split())
        minutes = 5 * math.ceil(words / WORDS_PER_MINUTE / 5)
        lines.append(f"| {int(path.stem.split('_')[0])}. {title} | {words:,} | about {minutes} min |")
    return "\n".join(lines) + "\n"


def main(out_dir="book/figures") -> int:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "reading_times.md").write_text(reading_times())
    fig = pipeline_figure()
    # no date or random ids in the file: the same minirt draws the same bytes
    fig.savefig(out / "pipeline.svg", metadata={"Date": None})
    plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
