"""Draw the figures of the book's prose pages (``book/figures/``), which have no notebook to draw them.

``make book`` runs this before it builds, so a figure is made from the installed minirt every time and
never stored stale; the folder is not committed. Usage: ``python scripts/book_figures.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "minirt"  # the SVG's element ids from a fixed salt, not at random
import matplotlib.pyplot as plt  # noqa: E402

import minirt  # noqa: E402
from minirt.plotting import dag_legend, style  # noqa: E402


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


def main(out_dir="book/figures") -> int:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = pipeline_figure()
    # no date or random ids in the file: the same minirt draws the same bytes
    fig.savefig(out / "pipeline.svg", metadata={"Date": None})
    plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
