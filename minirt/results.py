"""Reading the stored results (``results/<name>.csv`` and ``<name>_curves.csv``, written by
``python -m minirt sweep``) and setting them beside the paper's numbers (:mod:`minirt.paper`)."""

from __future__ import annotations

from pathlib import Path

# the comparisons live in minirt.compare; their names stay here, where the chapters and courses first met them
from .compare import (  # noqa: F401
    ALPHA, ORDERING_TEST, EXACT_TEST, NORMALISATION, ORDER_WORDS, metric, welch, versus_exact,
    family, normalised, average_by_family, tested_order, order, tested_text, order_text, stats,
    agreement, budgets_differ, ordering_verdicts, family_verdicts, leaders, difference,
)
from .checks import parse_json, read_json
from .paper import paper_result
# the files: their columns and their one checked reader live in minirt.runs; read_eval stays here too,
# where the course assignments first met it
from .runs import CURVE_COLUMNS, SUMMARY_COLUMNS, final_eval, read_csv, read_eval, read_text  # noqa: F401


def _checkout_results() -> Path | None:
    from .provenance import checkout_root

    root = checkout_root()
    return root / "results" if root is not None and (root / "results").is_dir() else None


RESULTS_DIR = _checkout_results()
"""``results/`` of the repository checkout minirt runs from (an editable install or the source
tree); ``None`` for an installed wheel, which ships no results: pass ``results_dir=`` then.

:meta hide-value:
"""

OWN_EVAL_EPISODES_SINCE = "766c4bb"
"""The commit from which no two runs of different seeds share an evaluation episode (before it, runs of
neighbouring seeds shared most of them, so the evaluation SE over seeds came out too small). Runs of
one seed in different variants play the same episodes: a paired design."""


def own_eval_episodes(rows: list[dict]) -> str:
    """Whether the runs behind summary ``rows`` were evaluated on episodes of their own: ``"all runs"``,
    ``"no run"``, ``"some runs"``, from the commits the rows name (``"unknown"`` where git cannot tell)."""
    from .provenance import commit_descends

    answers = {commit_descends(c, OWN_EVAL_EPISODES_SINCE) for r in rows
               for c in str(r.get("minirt_commit") or "").split()}
    if None in answers or not answers:
        return "unknown"
    return "all runs" if answers == {True} else "no run" if answers == {False} else "some runs"


def _results_dir(results_dir) -> Path:
    if results_dir is not None:
        return Path(results_dir)
    if RESULTS_DIR is None:
        raise ValueError("this minirt is installed without the repository, whose results/ holds the stored "
                         "results: pass results_dir= (a clone's results/ folder)")
    return RESULTS_DIR


def load_record(name: str, results_dir=None) -> dict:
    """A stored JSON record of ``results/`` by its file name (``"speedup_cpu.json"``,
    ``"bench_training_cpu.json"``, ``"zero_out_cartpole.json"``), read as every file handed to minirt is
    (:func:`minirt.checks.read_json`: a regular file, not a link, of bounded size, no key twice)."""
    if not (isinstance(name, str) and Path(name).name == name and name.endswith(".json") and name != ".json"):
        raise ValueError(f"name must be the file name of a JSON record in results/, e.g. 'speedup_cpu.json'; "
                         f"got {name!r}"[:200])
    return read_json(_results_dir(results_dir) / name, "stored record of results/")


def load_results(name: str, results_dir=None) -> list[dict]:
    """One row per env, variant and delta (see :func:`minirt.sweep.aggregate`)."""
    return read_csv(_results_dir(results_dir) / f"{name}.csv", SUMMARY_COLUMNS, ("env_id", "variant", "delta"),
                 summary=True)


def load_curves(name: str, results_dir=None) -> list[dict]:
    """Learning curves: per env, variant, delta and env-step bin, mean and SE over seeds."""
    return read_csv(_results_dir(results_dir) / f"{name}_curves.csv", CURVE_COLUMNS,
                 ("env_id", "variant", "delta", "env_steps"))


def with_paper(rows: list[dict]) -> list[dict]:
    """``rows`` with the paper's mean, SE, scale and source table added (None where it has none)."""
    out = []
    for row in rows:
        ref = paper_result(row["env_id"], row["variant"], row["delta"])
        out.append({**row, "paper_mean": ref["mean"] if ref else None, "paper_se": ref["se"] if ref else None,
                    "paper_n_seeds": ref["n_seeds"] if ref else None,
                    "paper_scale": ref["scale"] if ref else None, "paper_source": ref["source"] if ref else None})
    return out


def pm(mean, se, digits: int = 3) -> str:
    """``"mean ± se"`` with ``digits`` decimals (``"-"`` for a missing mean, no ``±`` for a missing SE)."""
    if mean is None or mean != mean:
        return "-"
    return f"{mean:.{digits}f}" + (f" ± {se:.{digits}f}" if se is not None and se == se else "")


class Table:
    """A results table: aligned text when printed, an HTML table in a notebook and in the book.

    ``header`` names the columns, ``body`` holds rows of strings; the columns in ``numeric`` (by
    name, or by index into ``header``) are right-aligned and never wrapped. The HTML (a pandas
    ``Styler`` with an id hashed from the content, so that the output is the same on every run;
    class ``minirt-table``, styled by the book's ``_assets/minirt.css``) wraps long cells, so that
    the table fits the text column; ``caption`` says what every row shares (units, seeds, steps)."""

    def __init__(self, header, body, caption: str = "", numeric=()):
        self.header, self.body, self.caption = tuple(header), [tuple(r) for r in body], caption
        self.numeric = set()
        for column in numeric:
            if isinstance(column, int) and not isinstance(column, bool) and 0 <= column < len(self.header):
                column = self.header[column]
            if column not in self.header:
                raise ValueError(f"numeric must name columns of header {self.header!r} or give their "
                                 f"indices 0..{len(self.header) - 1}; got {column!r}")
            self.numeric.add(column)

    def __str__(self) -> str:
        text = _format_table(self.header, self.body)
        return f"{self.caption}\n{text}" if self.caption else text

    __repr__ = __str__

    def _repr_html_(self) -> str:
        import hashlib

        import pandas as pd
        from pandas.io.formats.style import Styler

        frame = pd.DataFrame(self.body, columns=list(self.header))
        uid = hashlib.sha1(repr((self.header, self.body, self.caption)).encode()).hexdigest()[:10]
        styler = Styler(frame, uuid=uid, cell_ids=False).hide(axis="index")
        styler = styler.format(escape="html").format_index(escape="html", axis=1)  # "<name>" is text, not a tag
        styler = styler.set_table_attributes('class="minirt-table"')
        numeric = [name for name in self.header if name in self.numeric]
        if numeric:
            styler = styler.set_properties(subset=numeric, **{"text-align": "right", "white-space": "nowrap"})
        if self.caption:
            import html

            styler = styler.set_caption(html.escape(self.caption))
        return styler.to_html()


def _shared(rows, key, fmt=str) -> str | None:
    values = {r[key] for r in rows}
    return fmt(values.pop()) if len(values) == 1 else None


def comparison_table(rows: list[dict], digits: int = 3) -> Table:
    """:func:`with_paper` rows as a :class:`Table`: minirt's numbers beside the paper's.

    Seeds and agent steps go in the caption when every row shares them, in columns otherwise. A row
    whose runs were not all evaluated on episodes of their own (:func:`own_eval_episodes`: made before
    :data:`OWN_EVAL_EPISODES_SINCE`, when runs of neighbouring seeds shared their evaluation episodes and
    the SE over seeds came out too small) shows no evaluation return: its training return stands."""
    seeds, steps = _shared(rows, "n_seeds"), _shared(rows, "steps", lambda v: f"{v:,}")
    shared = [own_eval_episodes([r]) in ("no run", "some runs") for r in rows]
    header = ["env", "variant", "δ"] + (["seeds"] if seeds is None else []) + (
        ["agent steps"] if steps is None else []) + ["minirt final-10% return", "minirt eval return",
                                                     "paper", "paper scale"]
    body = []
    for r, hidden in zip(rows, shared):
        body.append([r["env_id"], r["variant"], str(r["delta"])] + ([str(r["n_seeds"])] if seeds is None else [])
                    + ([f"{r['steps']:,}"] if steps is None else [])
                    + [pm(r["final_return_mean"], r["final_return_se"], digits),
                       "shared episodes" if hidden else pm(r["eval_return_mean"], r["eval_return_se"], digits),
                       pm(r["paper_mean"], r["paper_se"], digits), r["paper_scale"] or "-"])
    parts = ([f"{seeds} seeds per row"] if seeds is not None else []) + (
        [f"{steps} agent steps per run"] if steps is not None else [])
    caption = "minirt: mean ± SE over seeds" + (f" ({', '.join(parts)})" if parts else "") + \
        "; the paper: its table's mean ± SE, at its own scale" + (
            f"; eval return: 'shared episodes' where runs of different seeds were evaluated on the same episodes "
            f"(before commit {OWN_EVAL_EPISODES_SINCE}), which makes its SE over seeds too small to report" if any(shared) else "")
    numeric = ("seeds", "agent steps", "minirt final-10% return", "minirt eval return", "paper")
    return Table(header, body, caption, numeric=[name for name in numeric if name in header])


def _format_table(header: tuple[str, ...], body: list[tuple[str, ...]]) -> str:
    widths = [max(len(line[k]) for line in (header, *body)) for k in range(len(header))]
    fmt = lambda line: "  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip()  # noqa: E731
    return "\n".join([fmt(header), fmt(tuple("-" * w for w in widths)), *map(fmt, body)])


def seed_table(rows: list[dict], digits: int = 1) -> Table:
    """A :class:`Table` of each seed's final-10% training return, one line per env, variant and delta.

    A mean over a few seeds can hide a seed that never learned; this shows them one by one.
    Rows without per-seed returns (summaries made before ``final_returns`` existed) are left out.
    """
    rows = [r for r in rows if r.get("final_returns")]
    seeds = sorted({s for r in rows for s in r["seeds"].split()}, key=int)
    header = ("env", "variant", "δ", *(f"seed {s}" for s in seeds))
    body = []
    for r in rows:
        value = dict(zip(r["seeds"].split(), r["final_returns"]))
        body.append((r["env_id"], r["variant"], str(r["delta"]),
                     *(f"{value[s]:.{digits}f}" if s in value else "-" for s in seeds)))
    return Table(header, body, "final-10% training return of each seed", numeric=header[3:])


def _sweep_runs(name: str, results_dir=None) -> tuple[Path, list]:
    """The results folder and the runs of the sweep file ``configs/<name>.yaml`` beside it
    (:func:`minirt.sweep.expand`), or a ``ValueError`` where there is no such file."""
    from . import sweep

    folder = _results_dir(results_dir)
    config = folder.parent / "configs" / f"{name}.yaml"
    if not config.is_file():
        raise ValueError(f"no sweep file {config} for the stored results {name!r}")
    return folder, sweep.expand(sweep.load_sweep(config))


def seed_evals(name: str, policy: str = "deterministic", results_dir=None) -> dict[tuple[str, str, str], dict[int, float]]:
    """The final evaluation of every run of sweep ``name``, seed by seed, from its archive
    (``results/runs/<name>/``, the sweep file ``configs/<name>.yaml``): ``{(env_id, variant, delta):
    {seed: mean return}}`` for ``policy`` (``"deterministic"`` or ``"sampled"``), runs without such an
    evaluation left out. Runs of one seed in different variants play the same episodes (from commit
    :data:`OWN_EVAL_EPISODES_SINCE` on): pair them by seed (:func:`minirt.compare.paired_order`)."""
    if policy not in ("deterministic", "sampled"):
        raise ValueError(f"policy must be 'deterministic' or 'sampled'; got {policy!r}")
    folder, runs = _sweep_runs(name, results_dir)
    out: dict[tuple[str, str, str], dict[int, float]] = {}
    for run in runs:
        mean, episodes, _ = final_eval(folder / "runs" / name / run.name, policy)
        if episodes:
            out.setdefault((run.env_id, run.variant, str(run.delta)), {})[run.seed] = mean
    return out


def run_configs(*names: str, results_dir=None) -> dict:
    """``{(variant, delta): run config}`` of the sweep files ``configs/<name>.yaml`` of ``names``, from
    each grid point's run of the first seed (a sweep's settings are the same on every env but ``env_id``: the last
    env's is kept), as :func:`minirt.compare.normalised` and :func:`minirt.compare.family` take them."""
    out = {}
    for name in names:
        _, runs = _sweep_runs(name, results_dir)
        first = min(run.seed for run in runs)
        for run in runs:
            if run.seed == first:
                out[run.variant, run.delta] = run.config
    return out


def summary_rows(*names: str, results_dir=None) -> list[dict]:
    """The stored summary rows of the sweeps ``names`` (:func:`load_results`), one list."""
    return [row for name in names for row in load_results(name, results_dir)]


RUN_CODE_FILE = "run_code.json"
"""The run-code fingerprint of each commit that made a stored result (``results/run_code.json``), written
by ``scripts/run_code.py`` from the git history (:func:`minirt.compare.run_code_fingerprint`)."""


def load_run_code(results_dir=None) -> dict[str, str]:
    """``{commit: fingerprint}`` from ``results/run_code.json`` (12-hex-digit commits and fingerprints,
    as summaries name them), checked like every results file; ``{}`` where there is none (an installed
    wheel without ``results_dir``, or a checkout without the file): then only runs of one commit count
    as the same code (:func:`minirt.compare.code_versions`)."""
    import re

    if results_dir is None and RESULTS_DIR is None:
        return {}
    path = _results_dir(results_dir) / RUN_CODE_FILE
    if not path.exists():
        return {}
    data = parse_json(read_text(path), path)
    table = data.get("fingerprints") if isinstance(data, dict) else None
    if not isinstance(table, dict):
        raise ValueError(f"{path}: must hold an object with 'fingerprints': {{commit: fingerprint}}")
    hexes = re.compile(r"[0-9a-f]{12}")
    for commit, value in table.items():
        if not (isinstance(commit, str) and hexes.fullmatch(commit) and isinstance(value, str)
                and hexes.fullmatch(value)):
            raise ValueError(f"{path}: fingerprints must map 12-hex-digit commits to 12-hex-digit "
                             f"fingerprints; got {str(commit)[:40]!r}: {str(value)[:40]!r}")
    return dict(table)


def overview(names, results_dir=None) -> tuple[dict, list[str], Table]:
    """The stored summaries ``names`` beside the paper's numbers, and where each came from.

    Returns ``(stored, missing, table)``: ``{name: rows}`` (:func:`with_paper`) of those stored, the
    names not run yet, and a :class:`Table` of each summary's sweep file, minirt commits (listed up
    to two, else counted), whether its runs evaluated on episodes of their own
    (:func:`own_eval_episodes`) and its hours of training."""
    stored, missing, body = {}, [], []
    folder = _results_dir(results_dir)
    for name in names:
        if not (folder / f"{name}.csv").exists():  # not run yet; a damaged file is refused, not skipped
            missing.append(name)
            continue
        stored[name] = with_paper(load_results(name, results_dir))
        commits = sorted({c[:7] + ("-dirty" if c.endswith("-dirty") else "")
                          for r in stored[name] for c in str(r["minirt_commit"]).split()})
        hours = sum(r.get("wall_time_s", 0) for r in stored[name]) / 3600
        body.append((name, str(stored[name][0].get("command", "")).removeprefix("python -m minirt sweep "),
                     ", ".join(commits) if len(commits) <= 2 else f"{len(commits)} (the CSV's minirt_commit column)",
                     own_eval_episodes(stored[name]), f"{hours:.1f}"))
    table = Table(("summary", "sweep file", "minirt commits", "own evaluation episodes", "training (h)"), body,
                  caption="the stored summaries: results/<summary>.csv, made by python -m minirt sweep <sweep "
                  "file>, archives in results/runs/<summary>/", numeric=("training (h)",))
    return stored, missing, table


def constant_policy_matches(name: str, action: int, results_dir=None) -> dict:
    """For each (env_id, variant, delta) of the sweep ``name``: ``(matches, runs)``, how many of its
    archived runs' final greedy evaluations a constant policy (always ``action``) reproduces exactly on
    the same episodes (each run's own, :func:`minirt.rl.common.evaluation_seed`). Where every run
    matches, the greedy evaluation measures the episodes' layouts rather than what was learned."""
    from functools import cache

    from .envs import make_env
    from .rl.common import evaluation_seed

    folder, runs = _sweep_runs(name, results_dir)

    @cache  # runs of one seed share their evaluation episodes in every variant
    def constant_return(env_id, run_seed, episodes):
        total, first = 0.0, evaluation_seed(run_seed, 0, episodes)
        for i in range(episodes):
            env = make_env(env_id)
            env.reset(seed=first + i)
            done = False
            while not done:
                _, reward, terminated, truncated, _ = env.step(action)
                total, done = total + reward, terminated or truncated
            env.close()
        return total / episodes

    out: dict = {}
    for run in runs:
        greedy, episodes, _ = final_eval(folder / "runs" / name / run.name)
        if not episodes:
            continue
        key = (run.env_id, run.variant, str(run.delta))
        same, total = out.get(key, (0, 0))
        out[key] = (same + (abs(greedy - constant_return(run.env_id, run.seed, episodes)) < 1e-12), total + 1)
    return out
