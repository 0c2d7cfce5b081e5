"""One figure style for the book, and the drawing of :class:`minirt.PipelineDAG`."""

from __future__ import annotations

import math
from contextlib import contextmanager

import matplotlib as mpl
import matplotlib.pyplot as plt
from matplotlib.patches import FancyArrowPatch

__all__ = ["STYLE", "SMALLEST_FONT_PT", "COLORS", "SKIP_COLORS", "use_style", "style", "draw_dag", "plot_curves",
           "curve_grid", "ACTOR_STYLE", "depth_panels", "SAC_KIND_STYLE", "layers_figure",
           "family_bars", "LiveCurves", "slider_gallery", "show_widget"]

STYLE = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "figure.figsize": (6.4, 3.6),
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
    "legend.title_fontsize": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": False,
    "legend.frameon": False,
    "lines.linewidth": 1.8,
    "svg.hashsalt": "minirt",  # stable SVG ids, so stored outputs do not change between runs
}
"""matplotlib rcParams used by every figure of the book."""

SMALLEST_FONT_PT = 9
"""The smallest font size (points) of any text in the book's figures (ticks, legends, labels in a
drawing). At the style's 100 dpi a figure shown at its natural width draws it 12.5 px high, just above
the book's smallest body text (code, 12 px); ``scripts/check_book.py`` fails on a figure shown so
narrow that this size drops below the page's smallest text, and ``tests/test_plotting.py`` on any
font smaller than this in minirt or the notebooks. So figures stay at most 6.8 in wide, the width of
the book's output column at a 1280 px window (688 px)."""

COLORS = {"main": "#4c4c4c", "skip": "#d1495b", "residual": "#2e86ab", "recurrent": "#8f5fb8",
          "cell": "#8f5fb8", "faint": "#d0d0d0", "obs": "#edae49", "action": "#00798c",
          "default": "#bbbbbb"}
"""Colours of edge kinds and node roles."""

SKIP_COLORS = {"none": "#4c4c4c", "proj-from-obs": "#edae49", "proj-to-action": "#d1495b",
               "proj-to-action-res": "#00798c", "all": "#8f5fb8"}
"""One colour per skip variant, used in every comparison plot."""


def use_style() -> None:
    """Apply :data:`STYLE` globally (the notebooks call this once)."""
    mpl.rcParams.update(STYLE)


@contextmanager
def style():
    """Apply :data:`STYLE` inside a ``with`` block only."""
    with mpl.rc_context(STYLE):
        yield


#: What each mark of a DAG drawing means, in the legend :func:`draw_dag` draws (edge kinds by colour).
DAG_MARKS = {"main": "one layer op", "skip": "temporal skip", "residual": "residual", "recurrent": "LSTM state",
             "cell": "LSTM cell state", "zero": "dashed: no layer op", "faint": "grey: off the action's paths",
             "obs": "observation", "hidden": "layer output", "out": "action output", "star": "the action drawn",
             "a": "the agent acts", "β": "the default policy acts"}


def dag_legend(fig, axes=None, ncol: int = 3):
    """One legend under ``fig`` for the DAG drawings on ``axes`` (default: all of ``fig``'s), each mark
    named once (:data:`DAG_MARKS`); for a figure of several drawings, each drawn with ``legend=False``.
    The figure should have ``layout="constrained"``, which makes room for the legend under the axes.
    Returns the legend."""
    handles = {}
    for ax in fig.axes if axes is None else axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    order = list(DAG_MARKS.values())
    labels = sorted(handles, key=lambda label: order.index(label) if label in order else len(order))
    return fig.legend([handles[k] for k in labels], labels, loc="outside lower center", ncol=ncol,
                      fontsize=SMALLEST_FONT_PT, frameon=False)


def _dag_marks(ax, kinds, dashed: bool, faint: bool, layers: int, acts: set) -> None:
    """Invisible stand-ins for the marks of a DAG drawing, labelled (:data:`DAG_MARKS`), for its legend."""
    from matplotlib.lines import Line2D

    marks = [Line2D([], [], color=COLORS[k], lw=1.3, label=DAG_MARKS[k]) for k in DAG_MARKS if k in kinds]
    if dashed:
        marks.append(Line2D([], [], color=COLORS["main"], lw=1.3, linestyle="--", label=DAG_MARKS["zero"]))
    if faint:
        marks.append(Line2D([], [], color=COLORS["faint"], lw=1, label=DAG_MARKS["faint"]))
    node = dict(linestyle="none", marker="o", markersize=7, markeredgecolor=COLORS["main"])
    marks += [Line2D([], [], markerfacecolor=COLORS["obs"], label=DAG_MARKS["obs"], **node)]
    if layers > 1:
        marks.append(Line2D([], [], markerfacecolor="white", label=DAG_MARKS["hidden"], **node))
    marks += [Line2D([], [], markerfacecolor=COLORS["action"], label=DAG_MARKS["out"], **node),
              Line2D([], [], linestyle="none", marker="*", markersize=11, color=COLORS["action"],
                     label=DAG_MARKS["star"])]
    for actor, color in (("a", COLORS["action"]), ("β", COLORS["default"])):
        if actor in acts:
            marks.append(Line2D([], [], linestyle="none", marker=f"${actor}$", markersize=7, color=color,
                                label=DAG_MARKS[actor]))
    for mark in marks:
        ax.add_line(mark)


def draw_dag(dag, ax=None, step=None, window=None, title=None, legend=True):
    """Draw ``dag`` around the action at ``step``; see :meth:`minirt.PipelineDAG.draw`."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.8, 0.6 * dag.num_layers + 2.6), layout="constrained")
    t_action, tau = dag._reference_step(step)
    strong = dag.ancestors(t_action)
    lags = dag.observation_lags(t_action)
    span = max(lags) + 1 if window is None else window
    t_min = max(0, t_action - span)
    n = dag.num_layers

    def x(node):
        return float(dag.node_time(node))

    def visible(node):
        return t_min - 1e-9 <= x(node) <= t_action + 1e-9

    acts, kinds, dashed, faint = set(), set(), False, False  # what is drawn, for the legend
    # env steps: who acts
    for row in dag.timeline(min(dag.horizon, t_action)):
        if row.step < t_min:
            continue
        agent = row.actor == "agent"
        acts.add("a" if agent else "β")
        ax.axvline(row.step, color=COLORS["faint"], lw=0.8, zorder=0)
        ax.text(row.step, n + 0.55, "a" if agent else "β", ha="center", va="bottom", fontsize=SMALLEST_FONT_PT,
                color=COLORS["action"] if agent else COLORS["default"])
    # edges
    for src, dst, w, kind in dag.edges():
        if not (visible(src) and visible(dst)):
            continue
        on_path = src in strong and dst in strong
        color = COLORS[kind] if on_path else COLORS["faint"]
        if on_path:
            kinds.add(kind)
            dashed |= w == 0
        faint |= not on_path
        straight = kind == "main" and src[0] == dst[0] - 1
        rad = 0.0 if straight else (0.25 if kind in ("skip", "residual") else -0.6)
        if kind == "cell":
            rad = 0.6
        ax.add_patch(FancyArrowPatch((x(src), src[0]), (x(dst), dst[0]),
                                     connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                                     mutation_scale=8, lw=1.3 if on_path else 0.7, color=color,
                                     linestyle="--" if w == 0 else "-", zorder=1 if on_path else 0,
                                     shrinkA=4, shrinkB=4))
    # nodes
    for tick in range(dag.num_ticks):
        for j in range(0, n + 1):
            node = (j, tick)
            if not visible(node):
                continue
            on_path = node in strong
            face = COLORS["obs"] if j == 0 else ("white" if j < n else COLORS["action"])
            ax.scatter([x(node)], [j], s=60 if on_path else 25, zorder=3,
                       facecolor=face if on_path else "white",
                       edgecolor=COLORS["main"] if on_path else COLORS["faint"], linewidth=1)
    ax.scatter([x((n, tau))], [n], s=160, marker="*", color=COLORS["action"], zorder=4)
    ax.set_ylim(-0.5, n + 1.0)
    ax.set_xlim(t_min - 0.3, t_action + 0.3)
    ax.set_yticks(range(n + 1), ["obs"] + [str(j) for j in range(1, n + 1)])
    ax.set_xticks(range(math.ceil(t_min), t_action + 1))
    ax.set_xlabel("time (env steps)")
    ax.set_ylabel("layer")
    if title is None:
        title = (f"{dag.mode}, N={n}, δ={dag.delta}, skip={dag.skip}: action at step {t_action} sees "
                 f"lags {lags[0]}..{lags[-1]}" if len(lags) > 1 else
                 f"{dag.mode}, N={n}, δ={dag.delta}, skip={dag.skip}: action at step {t_action} sees lag {lags[0]}")
    ax.set_title(title)
    _dag_marks(ax, kinds, dashed, faint, n, acts)
    if legend:
        dag_legend(ax.figure, [ax])
    return ax


PAPER_MARK = {"marker": "<", "markersize": 7, "linestyle": "none"}


def plot_curves(curves, env_id: str, delta: str = "1", variants=None, ax=None, paper: bool = True,
                legend: bool = True):
    """Learning curves of one env and delta: mean return over seeds with a +-1 SE band.

    ``curves`` come from :func:`minirt.results.load_curves`. With ``paper=True`` the paper's
    final result of each variant (at its own, larger scale) is marked on the right edge, on a
    second y-axis of its own (labelled so), so that the paper's far larger returns never flatten
    the curves. Env steps are labelled ``500k``, ``2.5M``. ``legend=False`` leaves the legend to
    the caller (:func:`curve_grid` draws one for all its panels).
    """
    import numpy as np
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    from .paper import paper_result

    rows = [r for r in curves if r["env_id"] == env_id and str(r["delta"]) == str(delta)]
    if not rows:
        raise ValueError(f"no curves for env_id={env_id!r}, delta={delta!r}")
    names = list(dict.fromkeys(r["variant"] for r in rows)) if variants is None else list(variants)
    if ax is None:
        _, ax = plt.subplots()
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    marks = []  # (paper's mean, colour)
    for k, name in enumerate(names):
        pts = [r for r in rows if r["variant"] == name]
        if not pts:
            continue
        x = np.array([r["env_steps"] for r in pts], dtype=float)
        y = np.array([r["return_mean"] for r in pts], dtype=float)
        se = np.nan_to_num(np.array([r["return_se"] for r in pts], dtype=float))
        kept = np.isfinite(y)  # spans where no episode ended (Freeway's fixed-length episodes): join their neighbours
        x, y, se = x[kept], y[kept], se[kept]
        colour = palette[k % len(palette)]
        ax.plot(x, y, color=colour, label=f"{name} ({max(r['n_seeds'] for r in pts)} seeds)")
        ax.fill_between(x, y - se, y + se, color=colour, alpha=0.2, linewidth=0)
        ref = paper_result(env_id, name, delta) if paper else None
        if ref is not None:
            marks.append((ref["mean"], colour))
    ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: _short_count(x)))
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(f"{env_id}, δ = {delta}")
    handles, _ = ax.get_legend_handles_labels()
    if marks:
        paper_ax = ax.twinx()
        paper_ax.spines["right"].set_visible(True)
        for mean, colour in marks:
            paper_ax.plot([1.0], [mean], color=colour, transform=paper_ax.get_yaxis_transform(), clip_on=False,
                          **PAPER_MARK)
        low, high = min(m for m, _ in marks), max(m for m, _ in marks)
        pad = 0.1 * (high - low) or 0.1 * abs(high) or 1.0
        paper_ax.set_ylim(min(0.0, low - pad), high + pad)
        paper_ax.set_ylabel("paper's final result (its scale)")
        handles.append(Line2D([], [], color=COLORS["main"], label="paper's final result (right axis)", **PAPER_MARK))
    if legend:
        ax.legend(handles=handles)
    ax.minirt_legend = handles  # for curve_grid's shared legend
    return ax


def curve_grid(curves, keys, cols: int = 2, panel_size=(3.4, 2.7)):
    """:func:`plot_curves` for each ``(env_id, delta)`` of ``keys``, ``cols`` panels a row, with one
    legend for all panels: in the grid's first empty slot, or under the grid when none is left.

    Give it one family of runs at a time (the same variants in every panel), so that one legend
    names every curve. Returns the figure; at the default size it is 6.8 in wide, the book's column.
    """
    keys = list(keys)
    if not keys:
        raise ValueError("keys must name at least one (env_id, delta)")
    cols = min(cols, len(keys))
    rows = -(-len(keys) // cols)
    free = rows * cols - len(keys)
    fig, axes = plt.subplots(rows, cols, figsize=(panel_size[0] * cols, panel_size[1] * rows + (0 if free else 1.0)),
                             squeeze=False, layout="constrained")
    handles = {}
    for ax, (env_id, delta) in zip(axes.flat, keys):
        for handle in plot_curves(curves, env_id, delta, ax=ax, legend=False).minirt_legend:
            handles.setdefault(handle.get_label(), handle)
    paper = handles.pop("paper's final result (right axis)", None)
    shown = list(handles.values()) + ([paper] if paper is not None else [])
    spare = list(axes.flat)[len(keys):]
    for ax in spare:
        ax.set_axis_off()
    if spare:
        spare[0].legend(handles=shown, loc="center")
    else:
        fig.legend(handles=shown, loc="outside lower center", ncol=2)
    return fig


ACTOR_STYLE = {
    "vanilla": dict(color=SKIP_COLORS["none"], marker="o", label="vanilla MLP"),
    "skip": dict(color=SKIP_COLORS["proj-to-action"], marker="s", label="MLP w/ skip to the action"),
    "instantaneous": dict(color="#2e86ab", marker="^", label="instantaneous (waits only)"),
}
"""Colour, marker and legend label of each kind of MLP actor (:func:`minirt.compare.actor_kind`) in the
figures that set depth and delay against each other."""


def depth_panels(items: list[dict], deltas, exact: bool = False, ylabel: str = "greedy evaluation return",
                 ylim=None, layers=(1, 2, 3, 4, 6)):
    """One panel per delta of ``deltas`` (two a row, 6.8 in wide): each kind of actor of
    :data:`ACTOR_STYLE` over its layers N, ``mean`` ± ``se`` of the items of
    :func:`minirt.compare.run_rows` (or :func:`~minirt.compare.exact_rows`) at that delta. The
    instantaneous actor has one depth, drawn across the panel. With ``exact`` the items' ``exact``
    values are drawn as dashed lines and the learned ones as points; without it, the points are joined
    and the instantaneous actor is its mean with a band of ± SE. Returns the figure."""
    deltas = list(deltas)
    if not deltas:
        raise ValueError("deltas must name at least one delta")
    cols = min(2, len(deltas))
    rows = -(-len(deltas) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.8, 2.8 * rows), sharey=True, squeeze=False,
                             layout="constrained")
    for ax in list(axes.flat)[len(deltas):]:
        ax.set_axis_off()
    for ax, delta in zip(axes.flat, deltas):
        for actor, look in ACTOR_STYLE.items():
            these = sorted((i for i in items if i["row"]["delta"] == delta and i["actor"] == actor),
                           key=lambda i: i["cfg"].mlp_layers)
            if not these:
                continue
            n = [i["cfg"].mlp_layers for i in these]
            if actor == "instantaneous":  # one depth: a line across the panel
                level = these[0]["exact" if exact else "mean"]
                ax.axhline(level, color=look["color"], lw=1, ls="--")
                if not exact:
                    ax.axhspan(level - these[0]["se"], level + these[0]["se"], color=look["color"], alpha=0.25, lw=0)
                    continue
            elif exact:
                ax.plot(n, [i["exact"] for i in these], color=look["color"], lw=1, ls="--")
            ax.errorbar(n, [i["mean"] for i in these], yerr=[i["se"] for i in these], ls="none" if exact else "-",
                        color=look["color"], marker=look["marker"], lw=1, ms=4, capsize=2)
        ax.set(title=f"δ = {delta}", xlabel="layers N", xticks=list(layers))
        if ylim is not None:
            ax.set_ylim(*ylim)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    if exact:
        handles = [plt.Line2D([], [], ls="none", **look) for look in ACTOR_STYLE.values()]
        handles.append(plt.Line2D([], [], color="gray", ls="--", lw=1, label="exact best of the architecture"))
    else:
        handles = [plt.Line2D([], [], **ACTOR_STYLE[a]) for a in ("vanilla", "skip")]
        depths = sorted({i["cfg"].mlp_layers for i in items if i["actor"] == "instantaneous"})
        handles.append(plt.Line2D([], [], color=ACTOR_STYLE["instantaneous"]["color"], ls="--", lw=1,
                                  label=f"instantaneous, N = {'/'.join(map(str, depths))} (band: ± SE)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=2)
    return fig


SAC_KIND_STYLE = {
    "vanilla": dict(color=SKIP_COLORS["none"], marker="o", mfc=SKIP_COLORS["none"], label="vanilla MLP"),
    "skip": dict(color=SKIP_COLORS["proj-from-obs"], marker="D", mfc="white", label="MLP w/ proj-from-obs"),
    "skip & aug": dict(color=SKIP_COLORS["proj-from-obs"], marker="s", mfc=SKIP_COLORS["proj-from-obs"],
                       label="MLP w/ proj-from-obs & aug"),
}
"""Colour, marker, marker face and legend label of the SAC actors that :func:`layers_figure` draws, by kind."""


def layers_figure(items: list[dict], band=None, band_label: str = "instantaneous SAC (band: ± SE)",
                  title: str = "", ylabel: str = "evaluation return (mean action)", styles: dict = SAC_KIND_STYLE):
    """Return against the number of layers N, one line per kind of actor of ``styles``: ``items`` have
    ``kind``, ``n`` (layers), ``mean`` and ``se``; ``band`` is ``(mean, se)`` of an agent drawn across the
    axes (dashed, with a band of ± SE), e.g. the undelayed SAC. 5.6 in wide. Returns the figure."""
    if not items:
        raise ValueError("items is empty: there is no actor to draw")
    fig, ax = plt.subplots(figsize=(5.6, 3.6), layout="constrained")
    for kind, look in styles.items():
        these = sorted((i for i in items if i["kind"] == kind), key=lambda i: i["n"])
        if these:
            ax.errorbar([i["n"] for i in these], [i["mean"] for i in these], yerr=[i["se"] for i in these],
                        lw=1, ms=4, capsize=2, **look)
    if band is not None:
        mean, se = band
        ax.axhline(mean, color="#2e86ab", ls="--", lw=1)
        ax.axhspan(mean - se, mean + se, color="#2e86ab", alpha=0.25, lw=0, label=band_label)
    ax.set(xlabel="layers N", xticks=sorted({i["n"] for i in items}), ylabel=ylabel, ylim=(0, None), title=title)
    fig.legend(loc="outside lower center", ncol=2)
    return fig


def family_bars(by_family: dict, xlabel: str = "return / undelayed agent's return"):
    """The normalised score of each kind of agent (:func:`minirt.compare.average_by_family`: ``mean`` ±
    ``se``) as horizontal bars, the vanilla and sequential agents grey and the others in the skip's
    colour, with the undelayed agent's 1 dashed. Returns the figure."""
    if not by_family:
        raise ValueError("by_family is empty: there is no score to draw")
    names = list(by_family)
    fig, ax = plt.subplots(figsize=(6.8, max(2.4, 0.29 * len(names))), layout="constrained")
    ax.barh(names, [by_family[n]["mean"] for n in names], xerr=[by_family[n]["se"] for n in names],
            color=[SKIP_COLORS["none"] if n.startswith(("vanilla", "sequential")) else SKIP_COLORS["proj-to-action"]
                   for n in names], capsize=2)
    ax.axvline(1.0, color="gray", lw=1, ls="--")
    ax.set(xlabel=xlabel, ylim=(-0.6, len(names) - 0.4))
    ax.invert_yaxis()
    return fig


def _short_count(x: float) -> str:
    """``2500000`` -> ``"2.5M"``, ``40000`` -> ``"40k"``: tick labels for step counts."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:g}{suffix}"
    return f"{x:g}"


class LiveCurves:
    """A learning-curve figure that redraws while training runs (in Jupyter or anywhere).

    ``curves.callback("label")`` returns a function for the ``callback=`` argument of
    :func:`minirt.rl.ppo.train` / :func:`minirt.rl.sac.train`: each metrics row adds a point
    (``x`` against ``y``, by default agent steps against the recent training return).
    """

    def __init__(self, title: str = "", x: str = "agent_steps", y: str = "recent_return",
                 xlabel: str = "agent steps", ylabel: str = "episode return (last episodes)", every: int = 1):
        self.x, self.y, self.every = x, y, every
        self.series: dict[str, tuple[list, list]] = {}
        self.fig, self.ax = plt.subplots()
        self.ax.set_title(title)
        self.ax.set_xlabel(xlabel)
        self.ax.set_ylabel(ylabel)
        self._handle = None
        self._calls = 0
        plt.close(self.fig)  # shown through the display handle only, not again at the cell's end

    def callback(self, label: str):
        xs, ys = self.series.setdefault(label, ([], []))
        (line,) = self.ax.plot([], [], label=label)
        self.ax.legend()

        def add(row):
            xs.append(row[self.x])
            ys.append(row[self.y])
            line.set_data(xs, ys)
            self._calls += 1
            if self._calls % self.every == 0:
                self.show()

        return add

    def show(self):
        """Draw the figure now (a display handle that updates in place under IPython)."""
        self.ax.relim()
        self.ax.autoscale_view()
        try:
            from IPython.display import display
        except ImportError:  # plain Python: nothing to update
            return
        if self._handle is None:
            self._handle = display(self.fig, display_id=True)
        else:
            self._handle.update(self.fig)


def show_widget(widget, text: str = "interactive figure: run the notebook to move its controls") -> None:
    """Display an ipywidgets ``widget`` with ``text`` as its plain-text form (what a viewer without
    widgets shows, and what the notebook stores beside the widget), instead of its ``repr``, a line
    of about 110 characters that runs past the column."""
    from IPython.display import display

    bundle = widget._repr_mimebundle_()
    bundle["text/plain"] = text
    display(bundle, raw=True)


def slider_gallery(draw, params: dict, defaults: dict | None = None, dpi: int = 100, label: str = "",
                   names: dict | None = None):
    """A kernel-free slider: ``draw(**values)`` precomputed for every combination of ``params``.

    ``params`` maps a keyword of ``draw`` to the list of its values; ``draw`` returns a matplotlib
    figure (closed here once saved). ``names`` gives the name a reader sees for a keyword (e.g.
    ``{"num_layers": "N", "delta": "δ"}``; default: the keyword). The result is an
    ``IPython.display.HTML`` object: one range slider per parameter and an image switched in the
    browser, so a reader of the static book can move the sliders without a kernel. ``dpi`` 100
    keeps a figure of the style's size legible at the book's column width. Keep the grid small:
    every combination is one embedded PNG.
    """
    import base64
    import hashlib
    import io
    import itertools
    import json

    from html import escape as html_escape

    from IPython.display import HTML

    shown = {k: k for k in params}
    for k, name in (names or {}).items():
        if k not in params:
            raise ValueError(f"names[{k!r}] names no parameter; the parameters are {list(params)}")
        shown[k] = str(name)
    keys = list(params)
    values = {k: list(v) for k, v in params.items()}
    for k, v in values.items():
        if not v:
            raise ValueError(f"params[{k!r}] must list at least one value")
    defaults = dict(defaults or {})
    for k in keys:
        defaults.setdefault(k, values[k][0])
        if defaults[k] not in values[k]:
            raise ValueError(f"defaults[{k!r}]={defaults[k]!r} is not one of params[{k!r}]={values[k]}")
    images = {}
    for combo in itertools.product(*(range(len(values[k])) for k in keys)):
        fig = draw(**{k: values[k][i] for k, i in zip(keys, combo)})
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
        plt.close(fig)
        images["-".join(map(str, combo))] = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    uid = "mg" + hashlib.sha1(json.dumps([getattr(draw, "__name__", ""), keys, [list(map(str, values[k]))
                                                                              for k in keys]]).encode()).hexdigest()[:10]
    start = [values[k].index(defaults[k]) for k in keys]
    controls = "".join(
        f'<label style="margin-right:1.5em">{html_escape(shown[k])} = <b id="{uid}-{k}-v">{values[k][s]}</b> '
        f'<input type="range" id="{uid}-{k}" min="0" max="{len(values[k]) - 1}" step="1" value="{s}" '
        f'style="vertical-align:middle"></label>'
        for k, s in zip(keys, start))
    html = f"""<div id="{uid}" class="minirt-slider-gallery">
<div style="font-size:0.9em">{label or "Move the sliders (works without a kernel):"}</div>
<div>{controls}</div>
<img id="{uid}-img" src="{images['-'.join(map(str, start))]}" alt="figure for the selected values" style="max-width:100%">
<script>
(function() {{
  const images = {json.dumps(images)};
  const keys = {json.dumps(keys)};
  const labels = {json.dumps({k: [str(v) for v in values[k]] for k in keys})};
  function update() {{
    const key = keys.map(n => document.getElementById("{uid}-" + n).value).join("-");
    keys.forEach(n => {{ document.getElementById("{uid}-" + n + "-v").textContent =
      labels[n][document.getElementById("{uid}-" + n).value]; }});
    document.getElementById("{uid}-img").src = images[key];
  }}
  keys.forEach(n => document.getElementById("{uid}-" + n).addEventListener("input", update));
}})();
</script>
</div>"""
    return HTML(html)


def _widget_values(widget) -> tuple[dict, dict]:
    """Every value each control of an ``ipywidgets.interactive`` offers, and its current value."""
    values, defaults = {}, {}
    for w in widget.kwargs_widgets:
        if hasattr(w, "_options_values"):            # selection slider, dropdown, toggle buttons
            vals = list(w._options_values)
        elif all(hasattr(w, a) for a in ("min", "max", "step")):  # int and float sliders
            if all(isinstance(getattr(w, a), int) for a in ("min", "max", "step")):
                vals = list(range(w.min, w.max + 1, w.step))
            else:
                count = int(round((w.max - w.min) / w.step)) + 1
                vals = [round(w.min + i * w.step, 10) for i in range(count)]
        else:                                          # fixed arguments
            vals = [w.get_interact_value()]
        values[w._kwarg], defaults[w._kwarg] = vals, w.get_interact_value()
    return values, defaults


def widget_positions(widget, max_positions: int = 200, seed: int = 0) -> list[dict]:
    """The positions of an ``ipywidgets.interactive`` to try: every combination of its controls'
    values, or, when there are more than ``max_positions``, a documented sample: each value of each
    control with the others at their defaults, every corner (each control at its first or last
    value), then combinations drawn at random (seeded) up to ``max_positions``.

    Controls: integer and float sliders (every step), selection sliders, dropdowns and toggle
    buttons (every option); fixed arguments keep their value.
    """
    return _positions(*_widget_values(widget), max_positions, seed)


def _positions(values: dict, defaults: dict, max_positions: int, seed: int) -> list[dict]:
    import itertools

    import numpy as np

    keys = list(values)
    if math.prod(len(v) for v in values.values()) <= max_positions:
        return [dict(zip(keys, combo)) for combo in itertools.product(*(values[k] for k in keys))]
    chosen = []

    def add(position):
        if position not in chosen:
            chosen.append(position)

    for k in keys:
        for v in values[k]:
            add({**defaults, k: v})
    for corner in itertools.product(*((values[k][0], values[k][-1]) for k in keys)):
        add(dict(zip(keys, corner)))
    rng = np.random.default_rng(seed)
    while len(chosen) < max_positions:
        add({k: values[k][rng.integers(len(values[k]))] for k in keys})
    return chosen


def check_widget(widget, max_positions: int = 200, seed: int = 0) -> str:
    """Call the function of an ``ipywidgets.interactive`` at every position of
    :func:`widget_positions` (output captured, figures closed); raise ``RuntimeError`` naming the
    positions where it fails. Returns one line saying how many positions were drawn, of how many."""
    from IPython.utils.capture import capture_output

    values, defaults = _widget_values(widget)
    positions = _positions(values, defaults, max_positions, seed)
    total = math.prod(len(v) for v in values.values())
    failed = []
    for position in positions:
        try:
            with capture_output():
                widget.f(**position)
        except Exception as err:  # noqa: BLE001 - every failure is reported below
            failed.append(f"{position}: {type(err).__name__}: {err}"[:300])
        finally:
            plt.close("all")
    if failed:
        raise RuntimeError(f"{len(failed)} of {len(positions)} widget positions fail, e.g. " + "; ".join(failed[:3]))
    which = f"all {total}" if len(positions) == total else f"{len(positions)} (a sample, see widget_positions) of {total}"
    return f"widget positions drawn without error: {which}"
