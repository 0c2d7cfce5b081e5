"""Reading the stored results (``results/<name>.csv`` and ``<name>_curves.csv``, written by
``python -m minirt sweep``) and setting them beside the paper's numbers (:mod:`minirt.paper`)."""

from __future__ import annotations

import csv
import io
import math
import stat
from pathlib import Path

# the comparisons live in minirt.compare; their names stay here, where the chapters and courses first met them
from .compare import (  # noqa: F401
    ALPHA, ORDERING_TEST, EXACT_TEST, NORMALISATION, ORDER_WORDS, metric, welch, versus_exact,
    family, normalised, average_by_family, tested_order, order, tested_text, order_text, stats,
    agreement, budgets_differ, ordering_verdicts, family_verdicts, leaders, difference,
)
from .paper import paper_result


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


_FLOATS = ("final_return_mean", "final_return_se", "eval_return_mean", "eval_return_se", "eval_length_mean",
           "sampled_eval_return_mean", "sampled_eval_return_se", "wall_time_s",
           "return_mean", "return_se", "length_mean")
_INTS = ("n_seeds", "steps", "env_steps", "agent_steps", "episodes", "unfinished")
_PAIRS = ("final_return", "eval_return", "sampled_eval_return", "return")  # <name>_mean with its <name>_se

SUMMARY_COLUMNS = ("env_id", "variant", "delta", "n_seeds", "seeds", "steps", "final_return_mean", "final_return_se",
                   "eval_return_mean", "eval_return_se", "minirt_commit")
"""The columns a summary (``results/<name>.csv``) must have; :func:`minirt.sweep.aggregate` writes more."""
CURVE_COLUMNS = ("env_id", "variant", "delta", "env_steps", "n_seeds", "return_mean", "return_se")
"""The columns a learning-curve file (``results/<name>_curves.csv``) must have."""
EVAL_COLUMNS = ("agent_steps", "episodes", "return_mean", "return_se", "length_mean", "unfinished")
"""The columns a run's ``eval.csv`` must have (``policy`` came later, and a file without it is the
deterministic policy's)."""
MAX_RESULTS_BYTES = 64 * 2**20
"""The largest results file read (the biggest stored one is under 1 MB)."""


def _results_dir(results_dir) -> Path:
    if results_dir is not None:
        return Path(results_dir)
    if RESULTS_DIR is None:
        raise ValueError("this minirt is installed without the repository, whose results/ holds the stored "
                         "results: pass results_dir= (a clone's results/ folder)")
    return RESULTS_DIR


def _text(path: Path) -> str:
    """The file's text, or a ``ValueError`` naming it: missing, not a regular file, too big, binary, not UTF-8.
    A byte-order mark is dropped."""
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ValueError(f"no stored results at {path}; make them with python -m minirt sweep "
                         "configs/<name>.yaml") from None
    except OSError as error:  # e.g. a symlink loop
        raise ValueError(f"cannot read {path}: {error.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise ValueError(f"{path} is {kind}, not a CSV file of results")
    with path.open("rb") as f:
        data = f.read(MAX_RESULTS_BYTES + 1)
    if len(data) > MAX_RESULTS_BYTES:
        raise ValueError(f"{path} is larger than {MAX_RESULTS_BYTES:,} bytes; not a results file of minirt")
    if b"\0" in data:
        raise ValueError(f"{path} holds binary data (a NUL byte at offset {data.index(bytes(1))}); not a CSV file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not UTF-8 text (byte {error.start}); not a CSV file of results") from None


def _number(path, line, key, text, kind):
    """``text`` of column ``key`` as a float (``""`` and ``nan``: missing) or a non-negative int."""
    where = f"{path}, line {line}, column {key}"
    try:
        value = float(text) if text.strip().lower() not in ("", "nan") else math.nan
    except ValueError:
        raise ValueError(f"{where}: {text[:40]!r} is not a number") from None
    if math.isinf(value):
        raise ValueError(f"{where}: {text[:40]!r} is not a finite number")
    if kind is int:
        if not (value >= 0 and value == int(value)):
            raise ValueError(f"{where}: {text[:40]!r} is not a whole number >= 0")
        return int(value)
    return value


def _check_delta(text: str, name: str) -> None:
    """``text`` is a δ of a run: a rational (``1/2``) or a random one (``1:1/4,2:3/4``)."""
    from .timing import as_fraction, random_delta

    try:
        if random_delta(text) is None:
            as_fraction(text, name=name)
    except ValueError as error:
        raise ValueError(f"{name}: {text[:40]!r} is not a delta ({str(error)[:200]})") from None


def _read(path: Path, required: tuple[str, ...], key: tuple[str, ...] = (), summary: bool = False) -> list[dict]:
    """The rows of a results CSV, numbers as numbers, each checked: the file is a UTF-8 text CSV with the
    ``required`` columns; every row has as many fields as the header; numbers are finite (``nan`` or empty:
    missing); a standard error is >= 0, present where its mean is (unless under 2 seeds) and missing where it
    is missing; in a ``summary``, the per-seed lists match ``n_seeds``; no two rows share the ``key`` columns. Else a
    ``ValueError`` naming the file and line."""
    path = Path(path)
    reader = csv.DictReader(io.StringIO(_text(path), newline=""))
    try:
        header = reader.fieldnames
        if not header:
            raise ValueError(f"{path} is empty; a results file starts with a header line")
        doubled = sorted({name for name in header if header.count(name) > 1})
        lacking = [name for name in required if name not in header]
        if doubled or lacking:
            raise ValueError(f"{path}: " + ("; ".join(
                ([f"the header repeats {doubled}"] if doubled else [])
                + ([f"the header lacks the columns {lacking}"] if lacking else [])))
                + f" (a file of this kind has {', '.join(required)})")
        rows, seen = [], {}
        for row in reader:
            line = reader.line_num
            if None in row or None in row.values():
                got = len(row) - (None in row) + len(row.get(None, ())) - sum(v is None for v in row.values())
                raise ValueError(f"{path}, line {line}: {got} fields, the header has {len(header)}")
            for name in _FLOATS + _INTS:
                if name in row:
                    row[name] = _number(path, line, name, row[name], int if name in _INTS else float)
            n = row.get("n_seeds", row.get("episodes"))  # what a standard error is over: seeds, or episodes
            for name in _PAIRS:
                if f"{name}_mean" in row and f"{name}_se" in row:
                    mean, se = row[f"{name}_mean"], row[f"{name}_se"]
                    if se < 0 or (math.isnan(mean) and not math.isnan(se)) or (
                            math.isnan(se) and not math.isnan(mean) and not (isinstance(n, int) and n < 2)):
                        raise ValueError(f"{path}, line {line}: {name}_se = {se} with {name}_mean = {mean}; a "
                                         "standard error is >= 0, and missing exactly where its mean is")
            if "delta" in row:
                _check_delta(row["delta"], f"{path}, line {line}, column delta")
            if row.get("final_returns"):
                row["final_returns"] = [_number(path, line, "final_returns", v, float)
                                        for v in row["final_returns"].split()]
            for name in ("seeds", "final_returns"):
                values = row.get(name)
                count = len(values.split() if isinstance(values, str) else values) if values else 0
                if summary and values and count != n:
                    raise ValueError(f"{path}, line {line}: {count} {name} for n_seeds = {n}")
            if key:
                ident = tuple(row[k] for k in key)
                if ident in seen:
                    raise ValueError(f"{path}, line {line} repeats line {seen[ident]} "
                                     f"({', '.join(f'{k}={v}' for k, v in zip(key, ident))})")
                seen[ident] = line
            rows.append(row)
    except csv.Error as error:  # a field over the csv module's limit, a stray quote
        raise ValueError(f"{path}, after line {reader.line_num}: not a readable CSV ({error})") from None
    return rows


def load_results(name: str, results_dir=None) -> list[dict]:
    """One row per env, variant and delta (see :func:`minirt.sweep.aggregate`)."""
    return _read(_results_dir(results_dir) / f"{name}.csv", SUMMARY_COLUMNS, ("env_id", "variant", "delta"),
                 summary=True)


def load_curves(name: str, results_dir=None) -> list[dict]:
    """Learning curves: per env, variant, delta and env-step bin, mean and SE over seeds."""
    return _read(_results_dir(results_dir) / f"{name}_curves.csv", CURVE_COLUMNS,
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


def read_eval(run_dir) -> list[dict]:
    """The evaluations of one run (``<run_dir>/eval.csv``), numbers as numbers; ``policy`` is one of
    :data:`minirt.rl.common.EVAL_POLICIES`."""
    rows = _read(Path(run_dir) / "eval.csv", EVAL_COLUMNS)
    for row in rows:
        row["policy"] = row.get("policy") or "deterministic"  # eval.csv before the column: deterministic only
    return rows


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
    from . import sweep

    if policy not in ("deterministic", "sampled"):
        raise ValueError(f"policy must be 'deterministic' or 'sampled'; got {policy!r}")
    folder, runs = _sweep_runs(name, results_dir)
    out: dict[tuple[str, str, str], dict[int, float]] = {}
    for run in runs:
        mean, episodes, _ = sweep.final_eval(folder / "runs" / name / run.name, policy)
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
    import json
    import re

    if results_dir is None and RESULTS_DIR is None:
        return {}
    path = _results_dir(results_dir) / RUN_CODE_FILE
    if not path.exists():
        return {}
    try:
        data = json.loads(_text(path))
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not JSON ({error.msg} at line {error.lineno})") from None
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

    from . import sweep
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
        greedy, episodes, _ = sweep.final_eval(folder / "runs" / name / run.name)
        if not episodes:
            continue
        key = (run.env_id, run.variant, str(run.delta))
        same, total = out.get(key, (0, 0))
        out[key] = (same + (abs(greedy - constant_return(run.env_id, run.seed, episodes)) < 1e-12), total + 1)
    return out
