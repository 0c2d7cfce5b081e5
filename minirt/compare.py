"""Comparing runs with each other and with the paper (:mod:`minirt.paper`): one stated test per
comparison, a stated family and Holm's correction where verdicts are counted, and the paper's
normalised score computed its way.

Everything a chapter states about an order of two results comes from here: :func:`tested_order` (Welch's
t-test on seed means, :data:`ORDERING_TEST`), :func:`paired_order` (a paired t-test, for runs that share
their evaluation episodes seed by seed), :func:`versus_exact` (a learned value against an exact one),
:func:`ordering_verdicts` and :func:`family_verdicts` (every pair of a table, ours against the paper's, then
corrected as one family), :func:`normalised` and :func:`average_by_family` (the paper's figure-1b score).
:mod:`minirt.results` reads the stored files and re-exports these names.
"""

from __future__ import annotations

import itertools
import math

ALPHA = 0.05
ORDERING_TEST = (f"Welch's t-test on the seed means, two-sided, at alpha = {ALPHA}, from each row's mean, "
                 "standard error and number of seeds (the paper's and ours alike)")
"""The one test every ordering on the book's pages uses."""


BUDGET_TOLERANCE = 0.1
"""Env-step budgets within this fraction of each other count as equal (:func:`budgets_differ`): at the same
agent steps, runs at delta > 1 end episodes at different env steps, a few per cent apart."""

FAMILY_CORRECTION = "Holm's step-down correction (Holm-Bonferroni), controlling the family-wise error rate at alpha"
"""How :func:`family_verdicts` corrects a family of tests."""


def holm(p_values) -> list[float]:
    """Holm-adjusted p-values (statsmodels' ``multipletests(method="holm")``), in the order given: a test
    of the family is decided at ``alpha`` when its adjusted p is below ``alpha``, which keeps the chance
    of any false decision in the family at most ``alpha``. ``[]`` for no tests."""
    p_values = [float(p) for p in p_values]
    if not p_values:
        return []
    if any(not 0 <= p <= 1 for p in p_values):   # NaN fails too
        raise ValueError(f"p_values must lie in [0, 1]; got {[p for p in p_values if not 0 <= p <= 1][:3]}")
    try:
        from statsmodels.stats.multitest import multipletests
    except ImportError:
        raise ImportError('Holm\'s correction needs statsmodels: pip install "minirt[stats]"') from None
    return [float(p) for p in multipletests(p_values, method="holm")[1]]


PAIRED_TEST = "a paired t-test on the per-seed differences, two-sided"
"""The test :func:`paired_order` uses: for two variants whose runs of one seed share their evaluation episodes."""


def paired_order(a_values, b_values, alpha: float = ALPHA) -> tuple[int, float]:
    """``(order, p)`` of two variants from their per-seed values, paired by seed (``a_values[i]`` and
    ``b_values[i]`` from the runs of one seed, e.g. evaluated on the same episodes), by
    :data:`PAIRED_TEST` (scipy's ``ttest_rel``): +1 if ``a`` is above ``b``, -1 below, 0 undecided. Equal
    differences on every seed: p = 0 if they are not zero (a constant shift), else 1."""
    a_values, b_values = [float(x) for x in a_values], [float(x) for x in b_values]
    if len(a_values) != len(b_values):
        raise ValueError(f"a_values and b_values must pair seed by seed; got {len(a_values)} and {len(b_values)}")
    if len(a_values) < 2:
        raise ValueError(f"a paired t-test needs at least 2 seeds; got {len(a_values)}")
    if not all(map(math.isfinite, a_values + b_values)):
        raise ValueError("a_values and b_values must be finite numbers")
    diffs = [x - y for x, y in zip(a_values, b_values)]
    mean = sum(diffs) / len(diffs)
    if all(d == diffs[0] for d in diffs):
        p = 0.0 if mean != 0 else 1.0
    else:
        from scipy import stats as scipy_stats

        p = float(scipy_stats.ttest_rel(a_values, b_values).pvalue)
    return (0 if p >= alpha else (1 if mean > 0 else -1)), p


def metric(env_id: str) -> str:
    """The metric the paper reports for an environment's table: the evaluation return of the mean
    action for MuJoCo (table 8's caption), the average training return elsewhere. Returns the
    prefix of the summary columns: ``"eval_return"`` or ``"final_return"``."""
    from .paper import domain

    return "eval_return" if domain(env_id) == "MuJoCo" else "final_return"


def welch(mean_a: float, se_a: float, n_a: int, mean_b: float, se_b: float, n_b: int) -> float:
    """Two-sided p-value of Welch's t-test that two means over seeds are equal, from summaries.

    ``se`` is the standard error of the mean over ``n`` seeds; the degrees of freedom are
    Welch-Satterthwaite's. Zero standard errors on both sides: 0 if the means differ, else 1.
    """
    from scipy import stats

    if min(n_a, n_b) < 2:
        raise ValueError(f"a t-test needs at least 2 seeds per side; got {n_a} and {n_b}")
    var_a, var_b = se_a ** 2, se_b ** 2
    total = var_a + var_b
    if total == 0:
        return 0.0 if mean_a != mean_b else 1.0
    t = (mean_a - mean_b) / math.sqrt(total)
    df = total ** 2 / (var_a ** 2 / (n_a - 1) + var_b ** 2 / (n_b - 1))
    return float(2 * stats.t.sf(abs(t), df))


EXACT_TEST = (f"a one-sample t-test of the seed mean against the exact value, two-sided, at alpha = {ALPHA}, "
              "with n - 1 degrees of freedom")
"""The one test every learned-against-exact comparison on the book's pages uses."""


def versus_exact(mean: float, se: float, n: int, exact: float, alpha: float = ALPHA) -> tuple[float, str]:
    """A learned value over ``n`` seeds (``mean`` and its standard error ``se``) against an exact one,
    by :data:`EXACT_TEST`: ``(p, verdict)``, the verdict ``"below"`` or ``"above"`` when the test
    tells them apart, else ``"undecided"`` (the seeds cannot tell the two apart: they may still
    differ by less than the noise)."""
    from scipy import stats

    if n < 2:
        raise ValueError(f"a t-test needs at least 2 seeds; got {n}")
    if se == 0:  # every seed the same: equal unless they differ beyond rounding
        p = 0.0 if abs(mean - exact) > 1e-9 * max(1.0, abs(exact)) else 1.0
    else:
        p = float(2 * stats.t.sf(abs(mean - exact) / se, n - 1))
    return p, ("undecided" if p >= alpha else ("below" if mean < exact else "above"))


NORMALISATION = ("each variant's return divided by that of the undelayed agent without delay (PPO or SAC, agent "
                 "'instantaneous', at delta = 1) on the same env, as the paper's section 5 normalises (its opening "
                 "paragraph: \"with respect to vanilla SAC or PPO performance without delay\"; table 8 has one SAC row "
                 "for every delta); the standard error of a ratio by the delta method; skip connections as in the "
                 "paper's figure 1b, the domain's default (section 5.2: proj-from-obs on MuJoCo, proj-to-action & res "
                 "on MinAtar and MiniGrid), the other skips left out; a kind's score the average over its n entries "
                 "(one per variant of that kind in each env and delta), with SE sqrt(sum of squared SEs) / n")
"""How :func:`normalised` and :func:`average_by_family` compute the paper's figure-1b score."""


def family(cfg) -> str:
    """The kind of agent a run config is, by its settings (not its name in a sweep file):
    ``"undelayed"``, ``"vanilla"``, ``"skip"``, and ``" & aug"`` (last actions or frames appended to
    the observation) or ``" & exact aug"`` (the agent's own last actions fed to the actor) after
    either, ``" & lstm"`` before those for an actor with an LSTM stage; ``"sequential"`` for the
    sequential agent."""
    if cfg.agent == "instantaneous":
        return "undelayed"
    base = "sequential" if cfg.agent == "sequential" else ("vanilla" if cfg.skip == "none" else "skip")
    if cfg.lstm:
        base += " & lstm"
    if cfg.last_actions and cfg.last_actions_input == "actor":
        return base + " & exact aug"
    if cfg.last_actions or cfg.frames > 1:
        return base + " & aug"
    return base


def normalised(rows: list[dict], configs: dict, every_skip: bool = False) -> list[dict]:
    """Summary rows divided by the undelayed agent without delay (:data:`NORMALISATION`), on the metric
    the paper reports for each env (:func:`metric`). ``configs`` maps ``(variant, delta)`` to the run
    config (``minirt.sweep.expand``); ``rows`` must hold the env's undelayed row at delta 1 (at most
    one), which is the baseline for every delta. Each item: ``env_id, delta, variant, family, mean,
    se``. Left out: the undelayed rows themselves (at delta > 1 they are the paper's SAC-repeat), the
    skips other than the domain's default unless ``every_skip`` (the paper's table 1 compares them
    all), and envs without a positive undelayed baseline."""
    from .paper import default_skip

    out = []
    for row in rows:
        cfg = configs[row["variant"], row["delta"]]
        kind = family(cfg)
        default = default_skip(row["env_id"])
        if kind == "undelayed" or (not every_skip and default is not None and kind != "sequential"
                                   and cfg.skip not in ("none", default)):
            continue
        key = metric(row["env_id"])
        refs = [r for r in rows if r["env_id"] == row["env_id"] and str(r["delta"]) == "1"
                and family(configs[r["variant"], r["delta"]]) == "undelayed"]
        if len(refs) > 1:
            raise ValueError(f"rows hold {len(refs)} undelayed agents at delta 1 on {row['env_id']} "
                             f"({', '.join(r['variant'] for r in refs)}); pass one")
        if not refs or not refs[0][f"{key}_mean"] > 0:
            continue
        m, s = row[f"{key}_mean"], row[f"{key}_se"]
        m0, s0 = refs[0][f"{key}_mean"], refs[0][f"{key}_se"]
        ratio = m / m0
        se = abs(ratio) * math.sqrt((s / m) ** 2 + (s0 / m0) ** 2) if m else s / m0
        out.append(dict(env_id=row["env_id"], delta=row["delta"], variant=row["variant"], family=kind,
                        mean=ratio, se=se))
    return out


def average_by_family(items: list[dict]) -> dict[str, dict]:
    """``{family: {"mean", "se", "entries", "tables"}}``: the normalised scores of :func:`normalised`
    averaged over each family's entries (:data:`NORMALISATION`). An entry is one item, a variant on
    one (env, delta): a table where several variants share a family (the skips of the paper's
    table 1) gives that family several entries, so ``entries`` (the n of the average) can exceed
    ``tables``, the distinct tables among them. An item's table is its ``table`` key where it has
    one (two sweeps that run the same env and delta, each with its own undelayed agent, are two
    tables), else its ``(env_id, delta)``."""
    out = {}
    for name in sorted({i["family"] for i in items}):
        group = [i for i in items if i["family"] == name]
        n = len(group)
        out[name] = dict(mean=sum(i["mean"] for i in group) / n,
                         se=math.sqrt(sum(i["se"] ** 2 for i in group)) / n, entries=n,
                         tables=len({i.get("table", (i["env_id"], i["delta"])) for i in group}))
    return out


def tested_order(a: tuple, b: tuple, alpha: float = ALPHA) -> tuple[int, float]:
    """:func:`order` of ``a`` and ``b`` and the p-value of :data:`ORDERING_TEST` that decided it;
    each is ``(mean, se, n_seeds)``."""
    p = welch(*a, *b)
    if p >= alpha:
        return 0, p
    return (1 if a[0] > b[0] else -1), p


def order(a: tuple, b: tuple, alpha: float = ALPHA) -> int:
    """+1 if ``a`` is above ``b`` by :data:`ORDERING_TEST`, -1 if below, 0 if the test cannot tell
    them apart; each is ``(mean, se, n_seeds)``."""
    return tested_order(a, b, alpha)[0]


ORDER_WORDS = {1: "above", -1: "below", 0: "undecided"}
"""How the pages name an order of :func:`order`, ``a`` above ``b``, below it, or undecided."""


def tested_text(sign: int, p: float, words: dict = ORDER_WORDS) -> str:
    """An order of :func:`tested_order` and its p-value in words: ``"above (p = 0.011)"``;
    ``words`` names the three orders (keys 1, -1, 0), e.g. ``{1: "ahead", -1: "behind", 0:
    "undecided"}``."""
    if set(words) != {1, -1, 0}:
        raise ValueError(f"words must name the orders 1, -1 and 0, got the keys {sorted(words)}")
    return f"{words[sign]} (p = {p:.2g})"


def order_text(a: tuple, b: tuple, alpha: float = ALPHA) -> str:
    """``a`` against ``b`` in words, with the p-value: e.g. ``"above (p = 0.011)"``, ``"undecided
    (p = 0.47)"``; each is ``(mean, se, n_seeds)``."""
    return tested_text(*tested_order(a, b, alpha))


def stats(row: dict, key: str = "final_return") -> tuple[float, float, int]:
    """A summary row's ``(mean, se, n_seeds)`` on the metric ``key`` (``"final_return"`` or
    ``"eval_return"``), the argument that :func:`order` and :func:`tested_order` take."""
    if key not in ("final_return", "eval_return"):
        raise ValueError(f"key must be 'final_return' or 'eval_return', got {key!r}")
    return row[f"{key}_mean"], row[f"{key}_se"], row["n_seeds"]


def agreement(paper: int, here: int) -> str:
    """``"agree"`` when two orders of :func:`order` are decided the same way, ``"disagree"`` when
    both are decided and opposite, else ``"undecided"``."""
    return "undecided" if paper == 0 or here == 0 else ("agree" if paper == here else "disagree")


def budgets_differ(a: dict, b: dict, tolerance: float = BUDGET_TOLERANCE) -> bool:
    """Whether two summary rows trained on env-step budgets apart by more than ``tolerance`` (a
    fraction of the larger): a sequential agent takes N env steps per agent step, so at the same
    agent steps it sees several times the env steps. Rows without ``env_steps`` compare ``steps``."""
    key = "env_steps" if a.get("env_steps") and b.get("env_steps") else "steps"
    low, high = sorted((a[key], b[key]))
    return high > 0 and (high - low) / high > tolerance


def ordering_verdicts(rows: list[dict], alpha: float = ALPHA) -> list[dict]:
    """Every pair of variants (same env and delta) that both minirt and the paper report, tested.

    ``rows`` come from :func:`minirt.results.with_paper`. For each pair, the paper's order and ours
    are each decided by :data:`ORDERING_TEST` on the metric of :func:`metric` (ours: that column's
    mean and SE over ``n_seeds``; the paper's: its mean, SE and seed count); ``verdict`` is their
    :func:`agreement`. A pair whose runs had budgets apart (:func:`budgets_differ`) is no verdict
    on the paper's claim: its ``verdict`` is ``"budgets differ"``. Each item: ``env, delta, a, b,
    metric, paper, here`` (+1: a above b, -1: below, 0: undecided), ``p_paper, p_here``,
    ``budgets`` (the two env-step budgets) and ``verdict``. These p-values are each one test's; to
    count verdicts over many pairs, correct them as one family (:func:`family_verdicts`).
    """
    out = []
    by_group = lambda r: (r["env_id"], r["delta"])  # noqa: E731
    for (env, delta), group in itertools.groupby(sorted(rows, key=by_group), key=by_group):
        key = metric(env)
        group = [r for r in group if r["paper_mean"] is not None and r[f"{key}_mean"] == r[f"{key}_mean"]
                 and r["n_seeds"] >= 2]
        for a, b in itertools.combinations(group, 2):
            there = [(r["paper_mean"], r["paper_se"], r["paper_n_seeds"]) for r in (a, b)]
            paper, p_paper = tested_order(*there, alpha)
            ours, p_here = tested_order(stats(a, key), stats(b, key), alpha)
            verdict = "budgets differ" if budgets_differ(a, b) else agreement(paper, ours)
            out.append(dict(env=env, delta=delta, a=a["variant"], b=b["variant"], metric=key, paper=paper, here=ours,
                            p_paper=p_paper, p_here=p_here, verdict=verdict,
                            budgets=(a.get("env_steps") or a["steps"], b.get("env_steps") or b["steps"]),
                            means_here=(a[f"{key}_mean"], b[f"{key}_mean"]),
                            means_paper=(a["paper_mean"], b["paper_mean"])))
    return out


def family_verdicts(verdicts: list[dict], alpha: float = ALPHA) -> list[dict]:
    """The pairs of :func:`ordering_verdicts` (or any items with ``p_here``, ``p_paper`` and the
    means they order) decided as one family: Holm's correction (:func:`holm`) over our p-values, and
    apart from it over the paper's, of every pair that is a verdict (pairs whose ``verdict`` is
    ``"budgets differ"`` stay out of the family and keep it). Each item is copied with
    ``p_here_holm`` and ``p_paper_holm``, and ``here``, ``paper`` and ``verdict`` decided on them;
    the single-test ones stay in ``p_here``, ``p_paper``. The family is what the caller passes:
    say which it is (:data:`FAMILY_CORRECTION`)."""
    tested = [v for v in verdicts if v["verdict"] != "budgets differ"]
    ours, theirs = holm([v["p_here"] for v in tested]), holm([v["p_paper"] for v in tested])
    adjusted = {id(v): (p, q) for v, p, q in zip(tested, ours, theirs)}
    out = []
    for v in verdicts:
        if id(v) not in adjusted:
            out.append(dict(v, p_here_holm=None, p_paper_holm=None))
            continue
        p, q = adjusted[id(v)]
        here = _sign(*v["means_here"]) if p < alpha else 0
        paper = _sign(*v["means_paper"]) if q < alpha else 0
        out.append(dict(v, here=here, paper=paper, p_here_holm=p, p_paper_holm=q, verdict=agreement(paper, here)))
    return out


def _sign(a: float, b: float) -> int:
    return 1 if a > b else -1 if a < b else 0


def leaders(rows: list[dict]) -> dict[tuple[str, str], tuple[str, str]]:
    """``{(env, delta): (best variant here, best variant in the paper)}`` for :func:`with_paper` rows,
    by the metric the paper reports for the env (:func:`metric`).

    Both are taken among the variants that have a paper number, so that the two are comparable;
    groups where none has one are left out. Ties go to the first row. A leader by the mean may
    not be ahead by the test: see :func:`ordering_verdicts`.
    """
    out = {}
    by_group = lambda r: (r["env_id"], r["delta"])  # noqa: E731
    for (env, delta), group in itertools.groupby(sorted(rows, key=by_group), key=by_group):
        key = f"{metric(env)}_mean"
        group = [r for r in group if r["paper_mean"] is not None and r[key] == r[key]]
        if group:
            out[env, delta] = (max(group, key=lambda r: r[key])["variant"],
                               max(group, key=lambda r: r["paper_mean"])["variant"])
    return out


def difference(a: dict, b: dict, key: str = "final_return") -> tuple[float, float]:
    """``b - a`` for two summary rows' ``<key>_mean``, and its standard error (their ``<key>_se`` combined)."""
    return b[f"{key}_mean"] - a[f"{key}_mean"], math.hypot(a[f"{key}_se"], b[f"{key}_se"])
