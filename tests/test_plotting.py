"""The figure style keeps every text of the book's figures at SMALLEST_FONT_PT or larger: the browser
check (scripts/check_book.py) measures a figure's smallest text as that size, so no code may ask for
less."""

import json
import re
from pathlib import Path

import matplotlib as mpl

from minirt.plotting import SMALLEST_FONT_PT, STYLE, style

ROOT = Path(__file__).resolve().parents[1]
# a font size given in code: fontsize=8, "fontsize": 8, size=8 in a text call, prop={"size": 8}
NUMERIC = re.compile(r"""(?:fontsize|labelsize|titlesize|"size"|'size')\s*[=:]\s*([0-9.]+)""")
NAMED = re.compile(r"""(?:fontsize|labelsize|titlesize)\s*[=:]\s*["'](xx-small|x-small|small|smaller)["']""")


def sources():
    for path in sorted((ROOT / "minirt").rglob("*.py")):
        yield path.relative_to(ROOT), path.read_text()
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        yield path.relative_to(ROOT), "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")


def test_no_code_asks_for_a_font_below_the_smallest_size():
    small = []
    for path, text in sources():
        small += [f"{path}: {m.group(0)}" for m in NUMERIC.finditer(text) if float(m.group(1)) < SMALLEST_FONT_PT]
        small += [f"{path}: {m.group(0)}" for m in NAMED.finditer(text)]
    assert not small, small


def test_the_style_draws_every_text_at_the_smallest_size_or_larger():
    with style():
        for key in ("font.size", "axes.titlesize", "axes.labelsize", "xtick.labelsize", "ytick.labelsize",
                    "legend.fontsize", "legend.title_fontsize", "figure.titlesize"):
            size = mpl.font_manager.FontProperties(size=mpl.rcParams[key]).get_size_in_points()
            assert size >= SMALLEST_FONT_PT, (key, size)
    assert STYLE["figure.dpi"] * SMALLEST_FONT_PT / 72 >= 12  # the book's code is 12 px


def curves_of(envs, variants=("a", "b")):
    return [{"env_id": e, "delta": "1", "variant": v, "env_steps": x, "return_mean": float(x), "return_se": 0.1,
             "n_seeds": 3} for e in envs for v in variants for x in (1000, 2000, 3000)]


def test_curve_grid_draws_one_legend_in_the_free_slot_or_under_the_grid():
    import matplotlib.pyplot as plt
    import pytest

    from minirt.plotting import curve_grid

    with style():
        fig = curve_grid(curves_of(["X-v0", "Y-v0", "Z-v0"]), [("X-v0", "1"), ("Y-v0", "1"), ("Z-v0", "1")])
        assert fig.get_size_inches()[0] == pytest.approx(6.8)
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        assert len(legends) == 1 and not fig.legends  # in the fourth, empty slot
        assert [t.get_text() for t in legends[0].get_texts()] == ["a (3 seeds)", "b (3 seeds)"]
        plt.close(fig)
        fig = curve_grid(curves_of(["X-v0", "Y-v0"]), [("X-v0", "1"), ("Y-v0", "1")])
        assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
        plt.close(fig)
        with pytest.raises(ValueError, match="keys"):
            curve_grid(curves_of(["X-v0"]), [])


def test_depth_panels_and_family_bars_draw_what_they_are_given():
    from types import SimpleNamespace

    import matplotlib.pyplot as plt
    import pytest

    from minirt.plotting import depth_panels, family_bars

    def item(actor, n, delta, mean):
        return dict(actor=actor, cfg=SimpleNamespace(mlp_layers=n), row=dict(delta=delta), mean=mean, se=0.1,
                    exact=mean + 0.2)

    items = [item("vanilla", n, d, n) for n in (1, 2) for d in ("1", "2")] + [item("instantaneous", 3, "1", 5.0)]
    with style():
        fig = depth_panels(items, ["1", "2"], exact=True, ylabel="y")
        axes = fig.axes
        assert len(axes) == 2 and fig.get_size_inches()[0] == pytest.approx(6.8)
        assert [line.get_ydata()[0] for line in axes[0].lines if line.get_linestyle() == "--"][-1] == 5.2
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert labels[-1] == "exact best of the architecture"
        plt.close(fig)
        fig = depth_panels(items, ["1", "2", "3"])   # an odd count: the spare slot is blank
        assert not fig.axes[3].axison
        assert "instantaneous, N = 3 (band: ± SE)" in [t.get_text() for t in fig.legends[0].get_texts()]
        plt.close(fig)
        fig = family_bars({"vanilla": dict(mean=0.5, se=0.1), "skip": dict(mean=0.8, se=0.1)})
        assert [round(p.get_width(), 3) for p in fig.axes[0].patches] == [0.5, 0.8]
        plt.close(fig)
        with pytest.raises(ValueError, match="deltas"):
            depth_panels(items, [])
        with pytest.raises(ValueError, match="by_family is empty"):
            family_bars({})


def test_a_dag_drawing_names_every_mark_it_draws_in_its_legend():
    import matplotlib.pyplot as plt

    import minirt
    from minirt.plotting import DAG_MARKS, dag_legend

    ax = minirt.PipelineDAG(3, skip="proj-to-action-res", delta=2).draw()
    texts = [t.get_text() for t in ax.figure.legends[0].get_texts()]
    for mark in ("main", "skip", "residual", "zero", "faint", "obs", "hidden", "out", "star", "a", "β"):
        assert DAG_MARKS[mark] in texts, (mark, texts)
    plt.close(ax.figure)
    # several drawings, one legend: each mark once, only the marks drawn (no LSTM here)
    fig, axes = plt.subplots(2, 1, layout="constrained")
    for axis, skip in zip(axes, ("none", "proj-to-action")):
        minirt.PipelineDAG(3, skip=skip).draw(axis, legend=False)
    assert not any(axis.get_legend() for axis in axes)
    texts = [t.get_text() for t in dag_legend(fig).get_texts()]
    assert len(texts) == len(set(texts)) and DAG_MARKS["skip"] in texts and DAG_MARKS["recurrent"] not in texts
    assert DAG_MARKS["β"] not in texts  # delta = 1: the agent acts at every step
    plt.close(fig)


def test_the_prose_pages_figures_are_drawn_the_same_every_time(tmp_path):
    from conftest import script

    figures = script("book_figures")
    figures.main(tmp_path / "a")
    figures.main(tmp_path / "b")
    first = (tmp_path / "a" / "pipeline.svg").read_bytes()
    assert first == (tmp_path / "b" / "pipeline.svg").read_bytes() and b"<svg" in first
