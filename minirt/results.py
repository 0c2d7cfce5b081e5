"""Reading the stored results (``results/<name>.csv`` and ``<name>_curves.csv``, written by
``python -m minirt sweep``) and setting them beside the paper's numbers (:mod:`minirt.paper`)."""

from __future__ import annotations

import csv
import itertools
import math
from pathlib import Path

from .paper import paper_result

RESULTS_DIR = Path(__file__).resolve().parents[1] / "results"
"""``results/`` of the repository checkout this package lives in."""

_FLOATS = ("final_return_mean", "final_return_se", "eval_return_mean", "eval_return_se", "eval_length_mean",
           "wall_time_s",
           "return_mean", "return_se")
_INTS = ("n_seeds", "steps", "env_steps")


def _read(path: Path) -> list[dict]:
    if not path.exists():
        raise ValueError(f"no stored results at {path}; make them with python -m minirt sweep configs/<name>.yaml")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for key in _FLOATS:
            if key in row:
                row[key] = float(row[key]) if row[key] not in ("", None) else float("nan")
        for key in _INTS:
            if key in row and row[key] not in ("", None):
                row[key] = int(float(row[key]))
        if row.get("final_returns"):
            row["final_returns"] = [float(v) for v in row["final_returns"].split()]
    return rows


def load_results(name: str, results_dir=None) -> list[dict]:
    """One row per env, variant and delta (see :func:`minirt.sweep.aggregate`)."""
    return _read(Path(results_dir or RESULTS_DIR) / f"{name}.csv")


def load_curves(name: str, results_dir=None) -> list[dict]:
    """Learning curves: per env, variant, delta and env-step bin, mean and SE over seeds."""
    return _read(Path(results_dir or RESULTS_DIR) / f"{name}_curves.csv")


def with_paper(rows: list[dict]) -> list[dict]:
    """``rows`` with the paper's mean, SE, scale and source table added (None where it has none)."""
    out = []
    for row in rows:
        ref = paper_result(row["env_id"], row["variant"], row["delta"])
        out.append({**row, "paper_mean": ref["mean"] if ref else None, "paper_se": ref["se"] if ref else None,
                    "paper_scale": ref["scale"] if ref else None, "paper_source": ref["source"] if ref else None})
    return out


def ordering_pairs(rows: list[dict], key: str = "final_return_mean") -> list[tuple[str, str, str, str, bool]]:
    """Every pair of variants (same env and delta) that both minirt and the paper have a number for.

    ``rows`` come from :func:`with_paper`. An item ``(env, delta, a, b, agrees)`` means the paper
    puts a above b (or level with it), and ``agrees`` says whether minirt does too (a tie in either
    counts as agreeing). Variants without a paper number, or whose ``key`` is NaN, are left out.
    """
    pairs = []
    for (env, delta), group in _paper_groups(rows, key):
        for a, b in itertools.combinations(group, 2):
            hi, lo = (a, b) if a["paper_mean"] >= b["paper_mean"] else (b, a)
            pairs.append((env, delta, hi["variant"], lo["variant"],
                          not (hi["paper_mean"] - lo["paper_mean"]) * (hi[key] - lo[key]) < 0))
    return pairs


def ordering_disagreements(rows: list[dict], key: str = "final_return_mean") -> list[tuple[str, str, str, str]]:
    """The pairs of :func:`ordering_pairs` that minirt and the paper order differently.

    An item ``(env, delta, a, b)`` means the paper puts a above b and minirt puts b above a.
    """
    return [(env, delta, a, b) for env, delta, a, b, agrees in ordering_pairs(rows, key) if not agrees]


def leaders(rows: list[dict], key: str = "final_return_mean") -> dict[tuple[str, str], tuple[str, str]]:
    """``{(env, delta): (best variant here, best variant in the paper)}`` for :func:`with_paper` rows.

    Both are taken among the variants that have a paper number, so that the two are comparable;
    groups where none has one are left out. Ties go to the first row.
    """
    out = {}
    for (env, delta), group in _paper_groups(rows, key):
        if group:
            here = max(group, key=lambda r: r[key])["variant"]
            out[env, delta] = (here, max(group, key=lambda r: r["paper_mean"])["variant"])
    return out


def difference(a: dict, b: dict, key: str = "final_return") -> tuple[float, float]:
    """``b - a`` for two summary rows' ``<key>_mean``, and its standard error (their ``<key>_se`` combined)."""
    return b[f"{key}_mean"] - a[f"{key}_mean"], math.hypot(a[f"{key}_se"], b[f"{key}_se"])


def _paper_groups(rows: list[dict], key: str):
    """``((env, delta), rows)`` per group, keeping the rows that have a paper number and a ``key`` that is not NaN."""
    by_group = lambda r: (r["env_id"], r["delta"])  # noqa: E731
    for group_key, group in itertools.groupby(sorted(rows, key=by_group), key=by_group):
        yield group_key, [r for r in group if r["paper_mean"] is not None and r[key] == r[key]]


def _pm(mean, se, digits: int) -> str:
    if mean is None or mean != mean:
        return "-"
    return f"{mean:.{digits}f}" + (f" ± {se:.{digits}f}" if se is not None and se == se else "")


def comparison_table(rows: list[dict], digits: int = 3) -> str:
    """A plain-text table of :func:`with_paper` rows: minirt's numbers beside the paper's."""
    header = ("env", "variant", "δ", "seeds", "agent steps", "minirt final-10% return", "minirt eval return",
              "paper", "paper scale")
    body = [(r["env_id"], r["variant"], str(r["delta"]), str(r["n_seeds"]), f"{r['steps']:,}",
             _pm(r["final_return_mean"], r["final_return_se"], digits),
             _pm(r["eval_return_mean"], r["eval_return_se"], digits),
             _pm(r["paper_mean"], r["paper_se"], digits), r["paper_scale"] or "-") for r in rows]
    return _format_table(header, body)


def _format_table(header: tuple[str, ...], body: list[tuple[str, ...]]) -> str:
    widths = [max(len(line[k]) for line in (header, *body)) for k in range(len(header))]
    fmt = lambda line: "  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip()  # noqa: E731
    return "\n".join([fmt(header), fmt(tuple("-" * w for w in widths)), *map(fmt, body)])


def seed_table(rows: list[dict], digits: int = 1) -> str:
    """A plain-text table of each seed's final-10% training return, one line per env, variant and delta.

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
    return _format_table(header, body)


def read_eval(run_dir) -> list[dict]:
    """The evaluations of one run (``<run_dir>/eval.csv``), numbers as numbers."""
    rows = _read(Path(run_dir) / "eval.csv")
    for row in rows:
        row["agent_steps"], row["episodes"], row["unfinished"] = (int(row["agent_steps"]), int(row["episodes"]),
                                                                   int(row["unfinished"]))
        row["length_mean"] = float(row["length_mean"])
    return rows
