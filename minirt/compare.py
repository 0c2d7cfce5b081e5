"""Comparing runs with each other and with the paper (:mod:`minirt.paper`): one stated test per
comparison, a stated family and Holm's correction where verdicts are counted, and the paper's
normalised score computed its way.

Everything a chapter states about an order of two results comes from here: :func:`tested_order` (Welch's
t-test on seed means, :data:`ORDERING_TEST`), :func:`paired_order` (a paired t-test, for runs that share
their evaluation episodes seed by seed), :func:`versus_exact` (a learned value against an exact one),
:func:`ordering_verdicts` and :func:`family_verdicts` (every pair of a table, ours against the paper's, then
corrected as one family), :func:`pair` and :func:`paired_pair` (one pair, by Welch's or the paired test, for a
family of the chapter's choosing), :func:`normalised` and :func:`average_by_family` (the paper's figure-1b
score). :func:`run_rows` and :func:`exact_rows` set a sweep's rows beside what theory says of them (the exact
age of each input, the exact best of each architecture on a toy env).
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
"""Env-step budgets within this fraction of each other count as equal (:func:`budgets_differ`), since at the
same agent steps runs at delta > 1 end their episodes at different env steps, a few per cent apart."""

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
"""The test :func:`paired_order` uses, for two variants whose runs of one seed share their evaluation episodes."""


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


def mean_se(values) -> tuple[float, float, int]:
    """``(mean, standard error, n)`` of the finite ``values`` (e.g. one number per seed), as the
    summaries give them and :func:`minirt.compare.order` takes them; the SE is nan for one value."""
    import numpy as np

    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan"), 0
    se = float(values.std(ddof=1) / math.sqrt(values.size)) if values.size > 1 else float("nan")
    return float(values.mean()), se, int(values.size)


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


def config_of(configs: dict, row: dict):
    """The run config of a summary row from ``configs`` (``{(variant, delta): config}``,
    :func:`minirt.results.run_configs`), or a ``ValueError`` naming the row that has none."""
    try:
        return configs[row["variant"], row["delta"]]
    except KeyError:
        raise ValueError(f"configs has no run config for variant {row['variant']!r} at delta {row['delta']!r}; "
                         "pass the run configs of the sweeps the rows come from (results.run_configs)") from None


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
    all), envs without a positive undelayed baseline, and rows whose env-step budget differs from the
    median of the delayed agents' at the same env and delta by more than :data:`BUDGET_TOLERANCE` (the
    sequential agent's, N times the others': :func:`budgets_differ`, as the ordering tests leave such
    pairs out)."""
    from .paper import default_skip

    out = []
    for row in rows:
        cfg = config_of(configs, row)
        kind = family(cfg)
        default = default_skip(row["env_id"])
        if kind == "undelayed" or (not every_skip and default is not None and kind != "sequential"
                                   and cfg.skip not in ("none", default)):
            continue
        key = metric(row["env_id"])
        refs = [r for r in rows if r["env_id"] == row["env_id"] and str(r["delta"]) == "1"
                and family(config_of(configs, r)) == "undelayed"]
        if len(refs) > 1:
            raise ValueError(f"rows hold {len(refs)} undelayed agents at delta 1 on {row['env_id']} "
                             f"({', '.join(r['variant'] for r in refs)}); pass one")
        if not refs or not refs[0][f"{key}_mean"] > 0:
            continue
        # an agent that saw several times the env steps of the others at its env and delta (the
        # sequential one: N env steps per agent step) is no entry of the same budget
        peers = sorted(r.get("env_steps") or r.get("steps") or 0 for r in rows if r["env_id"] == row["env_id"]
                       and str(r["delta"]) == str(row["delta"]) and family(config_of(configs, r)) != "undelayed")
        typical, own = peers[len(peers) // 2], row.get("env_steps") or row.get("steps")
        if own and typical and budgets_differ({"steps": own}, {"steps": typical}):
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


def ordering_verdicts(rows: list[dict], alpha: float = ALPHA, fingerprints: dict | None = None,
                      across_code: bool = False) -> list[dict]:
    """Every pair of variants (same env and delta) that both minirt and the paper report, tested.

    ``rows`` come from :func:`minirt.results.with_paper`. For each pair, the paper's order and ours
    are each decided by :data:`ORDERING_TEST` on the metric of :func:`metric` (ours: that column's
    mean and SE over ``n_seeds``; the paper's: its mean, SE and seed count); ``verdict`` is their
    :func:`agreement`. A pair whose runs had budgets apart (:func:`budgets_differ`) is no verdict
    on the paper's claim: its ``verdict`` is ``"budgets differ"``. Nor is a pair whose runs were made by
    code that differs (:func:`code_versions` over the two rows finds more than one version; the
    fingerprints of ``fingerprints``, by default the stored ones, :func:`minirt.results.load_run_code`):
    its ``verdict`` is ``"code differs"``, unless ``across_code`` declares such pairs compared on purpose
    (the page must then say so). Each item: ``env, delta, a, b,
    metric, paper, here`` (+1: a above b, -1: below, 0: undecided), ``p_paper, p_here``,
    ``budgets`` (the two env-step budgets) and ``verdict``. These p-values are each one test's; to
    count verdicts over many pairs, correct them as one family (:func:`family_verdicts`).
    """
    if fingerprints is None:
        from .results import load_run_code

        fingerprints = load_run_code()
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
            versions = len(code_versions([a, b], fingerprints))
            if budgets_differ(a, b):
                verdict = "budgets differ"
            elif versions > 1 and not across_code:
                verdict = "code differs"
            else:
                verdict = agreement(paper, ours)
            out.append(dict(env=env, delta=delta, a=a["variant"], b=b["variant"], metric=key, paper=paper, here=ours,
                            p_paper=p_paper, p_here=p_here, verdict=verdict, code_versions=versions,
                            budgets=(a.get("env_steps") or a["steps"], b.get("env_steps") or b["steps"]),
                            means_here=(a[f"{key}_mean"], b[f"{key}_mean"]),
                            means_paper=(a["paper_mean"], b["paper_mean"])))
    return out


NO_VERDICT = ("budgets differ", "code differs")
"""The verdicts of pairs that say nothing of the paper's claim (:func:`ordering_verdicts`), which stay out of a family."""


def family_verdicts(verdicts: list[dict], alpha: float = ALPHA) -> list[dict]:
    """The pairs of :func:`ordering_verdicts` (or any items with ``p_here``, ``p_paper`` and the
    means they order) decided as one family: Holm's correction (:func:`holm`) over our p-values, and
    apart from it over the paper's, of every pair that is a verdict (pairs whose ``verdict`` is
    ``"budgets differ"`` or ``"code differs"``, :data:`NO_VERDICT`, stay out of the family and keep it). Each item is copied with
    ``p_here_holm`` and ``p_paper_holm``, and ``here``, ``paper`` and ``verdict`` decided on them;
    the single-test ones stay in ``p_here``, ``p_paper``. Items whose ``p_paper`` is None (the paper
    states an order without numbers to test, :func:`pair`) keep their ``paper`` and stay out of the
    paper's family. The family is what the caller passes: say which it is (:data:`FAMILY_CORRECTION`)."""
    tested = [v for v in verdicts if v["verdict"] not in NO_VERDICT]
    paper_tested = [v for v in tested if v.get("p_paper") is not None]
    ours = dict(zip(map(id, tested), holm([v["p_here"] for v in tested])))
    theirs = dict(zip(map(id, paper_tested), holm([v["p_paper"] for v in paper_tested])))
    out = []
    for v in verdicts:
        if id(v) not in ours:
            out.append(dict(v, p_here_holm=None, p_paper_holm=None))
            continue
        p, q = ours[id(v)], theirs.get(id(v))
        here = _sign(*v["means_here"]) if p < alpha else 0
        paper = v.get("paper") if q is None else (_sign(*v["means_paper"]) if q < alpha else 0)
        verdict = "-" if paper is None else agreement(paper, here)
        out.append(dict(v, here=here, paper=paper, p_here_holm=p, p_paper_holm=q, verdict=verdict))
    return out


def _sign(a: float, b: float) -> int:
    return 1 if a > b else -1 if a < b else 0


def leaders(rows: list[dict]) -> dict[tuple[str, str], tuple[str, str]]:
    """``{(env, delta): (best variant here, best variant in the paper)}`` for
    :func:`minirt.results.with_paper` rows, by the metric the paper reports for the env (:func:`metric`).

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


def pair(a: tuple, b: tuple, paper_a: tuple | None = None, paper_b: tuple | None = None, /,
         stated: int | None = None, alpha: float = ALPHA, **labels) -> dict:
    """One pair put to :data:`ORDERING_TEST`: ours, ``a`` against ``b``, each ``(mean, se, n_seeds)``, and the
    paper's where it has both rows (``paper_a``, ``paper_b`` alike). Where it has not, ``stated`` is the
    order it states in words (+1: a above b, -1 below, 0 no difference), or None where it says nothing.
    The four tuples are positional. Returns ``labels`` (e.g. ``a="vanilla N=2"``, ``where="figure 6"``) with ``test="welch"``, ``here, p_here, means_here,
    paper, p_paper`` (None where not tested), ``means_paper`` and ``verdict`` (:func:`agreement`, ``"-"``
    where the paper says nothing): an item that :func:`family_verdicts` corrects with the others of its
    family and :func:`verdict_table` shows."""
    if (paper_a is None) != (paper_b is None):
        raise ValueError("paper_a and paper_b must both be given (the paper has both rows) or both be None")
    if stated not in (None, 1, -1, 0):
        raise ValueError(f"stated must be 1, -1, 0 or None; got {stated!r}")
    _check_labels(labels)
    here, p_here = tested_order(a, b, alpha)
    item = dict(labels, test="welch", here=here, p_here=p_here, means_here=(a[0], b[0]))
    if paper_a is not None:
        paper, p_paper = tested_order(paper_a, paper_b, alpha)
        item.update(paper=paper, p_paper=p_paper, means_paper=(paper_a[0], paper_b[0]))
    else:
        item.update(paper=stated, p_paper=None, means_paper=None)
    item["verdict"] = "-" if item["paper"] is None else agreement(item["paper"], here)
    return item


ITEM_KEYS = ("test", "seeds", "here", "p_here", "means_here", "paper", "p_paper", "means_paper", "verdict",
             "p_here_holm", "p_paper_holm")
"""The keys of a pair item (:func:`pair`, :func:`paired_pair`, :func:`family_verdicts`), which no label may take."""


def _check_labels(labels: dict) -> None:
    taken = sorted(set(labels) & set(ITEM_KEYS))
    if taken:
        raise ValueError(f"labels must not take a pair item's own keys {taken}; the item's keys: {', '.join(ITEM_KEYS)}")


def paired_pair(a: dict, b: dict, /, stated: int | None = None, alpha: float = ALPHA, **labels) -> dict:
    """One pair put to :data:`PAIRED_TEST`: ``a`` and ``b`` are ``{seed: value}`` (e.g. from
    :func:`minirt.results.seed_evals`), the runs of one seed evaluated on the same episodes; they are
    paired over the seeds both have (at least 2). ``stated`` and ``labels`` as in :func:`pair`, whose item
    this returns (``p_paper`` None: the paper gives no per-seed numbers), with ``test="paired"``,
    ``seeds`` (the paired seeds) and ``means_here`` (the two means over those seeds)."""
    if stated not in (None, 1, -1, 0):
        raise ValueError(f"stated must be 1, -1, 0 or None; got {stated!r}")
    _check_labels(labels)
    seeds = sorted(set(a) & set(b))
    if len(seeds) < 2:
        raise ValueError(f"a and b must share at least 2 seeds to pair; they share {seeds}")
    a_values, b_values = [a[s] for s in seeds], [b[s] for s in seeds]
    here, p_here = paired_order(a_values, b_values, alpha)
    means = (sum(a_values) / len(seeds), sum(b_values) / len(seeds))
    item = dict(labels, test="paired", seeds=seeds, here=here, p_here=p_here, means_here=means,
                paper=stated, p_paper=None, means_paper=None)
    item["verdict"] = "-" if stated is None else agreement(stated, here)
    return item


def paper_stats(row: dict) -> tuple[float, float, int] | None:
    """A :func:`minirt.results.with_paper` row's ``(mean, se, n_seeds)`` in the paper's table, or None
    where the paper has no such row: the ``paper_a``/``paper_b`` argument of :func:`pair`."""
    if row.get("paper_mean") is None:
        return None
    return row["paper_mean"], row["paper_se"], row["paper_n_seeds"]


def code_differs(item: dict) -> dict:
    """``item`` (of :func:`pair` or :func:`paired_pair`) marked as no verdict: its runs were made by code
    that differs (:func:`code_versions`), so :func:`family_verdicts` leaves it out of the family."""
    return dict(item, verdict="code differs")


def decision_text(sign: int | None, p: float | None, p_holm: float | None = None,
                  words: dict = ORDER_WORDS) -> str:
    """One side of a pair in words: ``"above (p = 0.011, Holm 0.033)"``; without ``p_holm`` the single
    test's ``"above (p = 0.011)"``; ``p`` None: an order stated, not tested (``"undecided (stated)"``);
    ``sign`` None: ``"-"`` (no order at all)."""
    if sign is None:
        return "-"
    if set(words) != {1, -1, 0}:
        raise ValueError(f"words must name the orders 1, -1 and 0, got the keys {sorted(words)}")
    if p is None:
        return f"{words[sign]} (stated)"
    return f"{words[sign]} (p = {p:.2g}" + ("" if p_holm is None else f", Holm {p_holm:.2g}") + ")"


def short_env(env_id: str) -> str:
    """An env's name as the tables give it: ``'MiniGrid-DoorKey-5x5-v0'`` -> ``'DoorKey-5x5'``,
    ``'MinAtar/Breakout-v0'`` -> ``'Breakout'``."""
    return env_id.split("/")[-1].removeprefix("MiniGrid-").removesuffix("-v0")


def verdict_table(verdicts: list[dict], caption: str, extra: tuple = ()):
    """The pairs of :func:`family_verdicts` (or of :func:`ordering_verdicts`, single tests) as a
    :class:`minirt.results.Table`: ``env`` (when they span several envs), ``a``, ``b``, the ``extra``
    columns (``(header, key)`` pairs, e.g. ``("the paper says", "where")``; ``"-"`` for an item without
    that key), then each side's order (:func:`decision_text`, with the Holm-adjusted p where the item
    has one) and the verdict. Where no pair has an order of the paper (a family of our own tests, e.g.
    variant against variant), the paper's column is left out, and so is the verdict column when every
    verdict is ``"-"``. ``caption`` names the test and the family."""
    from .results import Table

    if not verdicts:
        raise ValueError("verdicts is empty: there is no pair to show")
    by_env = len({v.get("env") for v in verdicts}) > 1
    with_paper = any(v["paper"] is not None for v in verdicts)
    with_verdict = with_paper or any(v["verdict"] != "-" for v in verdicts)
    body = []
    for v in verdicts:
        body.append(((short_env(v["env"]),) if by_env else ()) + (str(v["a"]), str(v["b"]))
                    + tuple(str(v.get(key, "-")) for _, key in extra)
                    + ((decision_text(v["paper"], v["p_paper"], v.get("p_paper_holm")),) if with_paper else ())
                    + (decision_text(v["here"], v["p_here"], v.get("p_here_holm")),)
                    + ((v["verdict"],) if with_verdict else ()))
    return Table(("env",) * by_env + ("a", "b") + tuple(h for h, _ in extra)
                 + ("paper: a vs b",) * with_paper + ("here: a vs b",) + ("verdict",) * with_verdict,
                 body, caption=caption)


VERDICTS = ("agree", "disagree", "undecided")
"""The verdicts :func:`verdict_counts` counts (a pair with budgets apart, or where the paper says nothing, is none of them)."""


def verdict_counts(verdicts: list[dict]) -> list[str]:
    """How many pairs agree, disagree and are undecided, per env in the order met and, for several
    envs, over all: ``["Empty-Random-5x5: 11 pairs: agree 4, disagree 0, undecided 7", ...]``."""
    envs = list(dict.fromkeys(v["env"] for v in verdicts))
    lines = []
    for env in envs + (["all"] if len(envs) > 1 else []):
        these = [v for v in verdicts if env in ("all", v["env"])]
        counts = ", ".join(f"{k} {sum(v['verdict'] == k for v in these)}" for k in VERDICTS)
        lines.append(f"{short_env(env) if env != 'all' else 'all'}: {len(these)} pairs: {counts}")
    return lines


def pairs_with(rows: list[dict], variants, alpha: float = ALPHA, across_code: bool = False) -> list[dict]:
    """Every pair of :func:`minirt.results.with_paper` ``rows`` (same env and delta) with one of
    ``variants`` in it, tested by :func:`ordering_verdicts` (``across_code`` as there) and corrected as
    one family (:func:`family_verdicts`), in the order of the rows' envs."""
    variants = set(variants)
    envs = list(dict.fromkeys(r["env_id"] for r in rows))
    chosen = [v for v in ordering_verdicts(rows, alpha, across_code=across_code)
              if v["a"] in variants or v["b"] in variants]
    return family_verdicts(sorted(chosen, key=lambda v: envs.index(v["env"])), alpha)


def plain_skip(cfg) -> str | None:
    """What the paper's table 1 compares of a run config: its skip connection for a delayed actor
    without augmentation or LSTM (``"none"`` for the vanilla one), ``"undelayed"`` for the undelayed
    agent, None for anything else (:func:`family`)."""
    kind = family(cfg)
    if kind == "undelayed":
        return "undelayed"
    return cfg.skip if kind in ("vanilla", "skip") else None


def skip_ablation(domain: str, rows: list[dict], configs: dict, paper_digits: int = 3):
    """The paper's table 1 for ``domain`` from summary ``rows`` (their ``configs`` by ``(variant,
    delta)``): each plain skip's (:func:`plain_skip`) normalised score per env (:func:`normalised`, every
    skip kept) and averaged over the envs (:func:`average_by_family`), beside the paper's
    (:data:`minirt.paper.SKIP_ABLATION`, to ``paper_digits`` decimals, its own precision). Returns
    ``(table, averaged, seeds, versions)``: the :class:`minirt.results.Table`, ``{skip: (mean, se)}``, the
    fewest seeds of a row, and ``{skip: its rows' versions of the run code}`` (:func:`code_versions`, the
    stored fingerprints; the undelayed agent's under ``"undelayed"``), which :func:`skip_pairs` checks."""
    from . import paper
    from .results import Table, load_run_code, pm
    from .skips import SKIPS

    if domain not in paper.SKIP_ABLATION:
        raise ValueError(f"domain must be one of {sorted(paper.SKIP_ABLATION)}; got {domain!r}")
    rows = [r for r in rows if plain_skip(config_of(configs, r))]
    if not rows:
        raise ValueError("rows hold no run of a plain skip or of the undelayed agent")
    scores = [dict(item, family=config_of(configs, item).skip)
              for item in normalised(rows, configs, every_skip=True)]
    averaged = {skip: (v["mean"], v["se"]) for skip, v in average_by_family(scores).items()}
    seeds = sorted({r["n_seeds"] for r in rows})
    steps = sorted({r["steps"] for r in rows})
    envs = sorted({r["env_id"] for r in rows})
    body = []
    for skip in sorted(averaged, key=SKIPS.index):
        by_env = {i["env_id"]: (i["mean"], i["se"]) for i in scores if i["family"] == skip}
        ref = paper.SKIP_ABLATION[domain].get(skip)
        body.append((skip, *(pm(*by_env[env], 3) for env in envs),
                     *([pm(*averaged[skip], 3)] if len(envs) > 1 else []),
                     pm(*ref, paper_digits) if ref else "-"))
    table = Table(("skip", *map(short_env, envs), *(["average"] if len(envs) > 1 else []), "paper's table 1"),
                  body, numeric=tuple(range(1, len(body[0]))),
                  caption=f"{domain}, PPO, {'/'.join(f'{n:,}' for n in steps)} agent steps, δ = 1, "
                  f"{'/'.join(map(str, seeds))} seeds; each return (training, last tenth) divided by the undelayed "
                  "PPO's on the same env (section 5's normalisation), every skip kept, as table 1 compares them; "
                  "the standard error of a ratio by the delta method, of the average sqrt(sum of squared SEs) / n. "
                  f"The paper's: 10M agent steps, {paper.SKIP_ABLATION_SEEDS} seeds, "
                  f"over its {domain} tasks.")
    fingerprints = load_run_code()
    versions = {skip: code_versions([r for r in rows if plain_skip(config_of(configs, r)) == skip], fingerprints)
                for skip in [*averaged, "undelayed"]}
    return table, averaged, min(seeds), versions


def skip_pairs(domain: str, averaged: dict, seeds: int, versions: dict, /, returns: dict | None = None,
               alpha: float = ALPHA, across_code: bool = False):
    """Each pair of skips of :func:`skip_ablation`'s ``averaged`` (the vanilla actor aside), ordered
    here and, where the paper's table 1 has both, there; here by the averaged scores over ``seeds``
    seeds, or by ``returns`` (``{skip: (mean, se, n_seeds)}`` of the return itself) where given. The
    pairs are one family, ours and the paper's each corrected by Holm. A pair whose rows (with the
    undelayed agent's that divide the scores, where no ``returns`` are given) span several versions of
    the run code (``versions``, :func:`skip_ablation`'s fourth value) is no verdict (``"code differs"``),
    unless ``across_code`` declares it (the page must then say so). Returns ``(table, verdicts)``."""
    from . import paper
    from .skips import SKIPS

    ref = paper.SKIP_ABLATION[domain]
    skips = [s for s in SKIPS if s in averaged and s != "none"]
    ordered = returns or {s: (*averaged[s], seeds) for s in skips}
    items = []
    for a, b in itertools.combinations(skips, 2):
        there = ((*ref[a], paper.SKIP_ABLATION_SEEDS), (*ref[b], paper.SKIP_ABLATION_SEEDS)) \
            if a in ref and b in ref else (None, None)
        item = pair(ordered[a], ordered[b], *there, alpha=alpha, a=a, b=b, env=domain)
        used = versions[a] | versions[b] | (set() if returns else versions["undelayed"])
        items.append(code_differs(item) if len(used) > 1 and not across_code else item)
    verdicts = family_verdicts(items, alpha)
    table = verdict_table(verdicts, caption=f"Normalised {domain} score of table 1"
                          + (", here the training return (last tenth) itself" if returns else "")
                          + f"; {family_caption(len(items))}; '-' where the paper's table 1 has no entry.")
    return table, verdicts


def family_caption(n: int, test: str = ORDERING_TEST) -> str:
    """What a caption says of ``n`` tests corrected as one family (:func:`family_verdicts`)."""
    return (f"test: {test}; the {n} pairs one family, ours and the paper's each corrected apart "
            f"({FAMILY_CORRECTION})")


def paper_rows_table(domain: str, table_name: str, rows: list[dict], configs: dict, envs: list[str],
                     digits: int = 3, paper_digits: int = 4):
    """The summary ``rows`` on ``envs`` (in that order) that the paper's ``table_name`` also has, beside
    its numbers (returns to ``digits`` decimals, the paper's to ``paper_digits``, its own precision), with
    each row's kind of agent (:func:`family`; ``configs`` by ``(variant, delta)``): the training return
    over the last tenth, the paper's metric for MinAtar and MiniGrid. Returns ``(table, rows)``, the
    rows with the paper's numbers (:func:`minirt.results.with_paper`); one env is named in the caption."""
    from .results import Table, pm, with_paper

    if not envs:
        raise ValueError("envs must name at least one env")
    rows = sorted((r for r in with_paper(rows) if r["env_id"] in envs and r["paper_mean"] is not None),
                  key=lambda r: envs.index(r["env_id"]))
    if not rows:
        raise ValueError(f"rows hold no row on {envs} that the paper's {table_name} has")
    by_env = len(envs) > 1
    steps = "/".join(f"{n:,}" for n in sorted({r["steps"] for r in rows}))
    seeds = "/".join(str(n) for n in sorted({r["n_seeds"] for r in rows}))
    paper_seeds = "/".join(str(n) for n in sorted({r["paper_n_seeds"] for r in rows}))
    body = [((short_env(r["env_id"]),) if by_env else ())
            + (r["variant"], family(config_of(configs, r)),
               pm(r["final_return_mean"], r["final_return_se"], digits), pm(r["paper_mean"], r["paper_se"], paper_digits))
            for r in rows]
    table = Table(("env",) * by_env + ("variant", "kind (compare.family)", "here", f"paper's {table_name}"), body,
                  caption=f"{domain}{'' if by_env else ' ' + short_env(envs[0])}, PPO, {steps} agent steps, δ = 1, "
                  f"{seeds} seeds: training return over the last tenth, mean ± SE; the paper's: 10M agent steps, "
                  f"{paper_seeds} seeds.", numeric=("here", f"paper's {table_name}"))
    return table, rows


CLAIM_WORDS = {1: "above", -1: "below", 0: "not told apart"}
"""How :func:`claim_table` names an order of a claim's two variants."""


def claim_table(verdicts: list[dict], claims=None):
    """The paper's claims (default :data:`minirt.paper.ORDERING_CLAIMS`) through the pairs of
    :func:`family_verdicts` that test them: for each pair of ``verdicts`` whose two variants a claim
    orders, our order and the paper's of the claim's upper variant against its lower one, in words
    (:data:`CLAIM_WORDS`, :func:`decision_text`) with the single and the Holm-adjusted p; a pair of unequal budgets or of
    differing code is no verdict. Returns a :class:`minirt.results.Table` (env, delta, claim, pair, here, in the paper)."""
    from .results import Table

    def side(sign, p, p_holm, verdict):
        if p_holm is None:
            return f"no verdict ({verdict}; p = {p:.2g} alone)"
        return decision_text(sign, p, p_holm, CLAIM_WORDS)

    body = [(v["env"], str(v["delta"]), claim, f"{upper} against {lower}",
             side(sign * v["here"], v["p_here"], v["p_here_holm"], v["verdict"]),
             side(sign * v["paper"], v["p_paper"], v["p_paper_holm"], v["verdict"]))
            for v, claim, upper, lower, sign in claim_pairs(verdicts, claims)]
    return Table(("env", "δ", "the paper's claim", "pair", "here", "in the paper"), body,
                 caption="the paper's claims through the test above, on our runs and on its numbers, each order "
                 "decided on the Holm-adjusted p of the family above")


def claim_pairs(verdicts: list[dict], claims=None):
    """``(verdict, claim, upper, lower, sign)`` for each pair of ``verdicts`` (:func:`family_verdicts`) whose
    two variants a claim (default :data:`minirt.paper.ORDERING_CLAIMS`) orders; ``sign`` turns the pair's
    order of ``a`` against ``b`` into the claim's of ``upper`` against ``lower``. The one matching of claims
    to pairs that :func:`claim_table` and :func:`findings` both read."""
    from . import paper as paper_module

    claims = paper_module.ORDERING_CLAIMS if claims is None else claims
    return [(v, claim, upper, lower, 1 if v["a"] == upper else -1)
            for v in verdicts for claim, upper, lower in claims if {v["a"], v["b"]} == {upper, lower}]


REPRODUCED = {1: "yes", -1: "no", 0: "cannot tell"}
"""How :func:`findings` answers "is the paper's claim reproduced here?" from our order of its two variants
(the claim's upper one above, below, or not told apart after the family's correction)."""


NOT_TESTED = "not tested"
"""The paper's side of a pair that is no verdict here, where our runs' budgets or code differ. Such a pair is
out of the family on both sides, so the paper's numbers are not put through the family's test either."""


def findings(verdicts: list[dict], claims=None) -> list[dict]:
    """The paper's claims, each pair that tests one, answered in a word (:data:`REPRODUCED`): ``yes`` where
    our runs put the claim's upper variant above its lower one on the Holm-adjusted p of the family
    (:func:`family_verdicts`), ``no`` where they put it below, ``cannot tell`` where the test does not decide
    at this budget, or where the pair is no verdict (budgets or run code differ: ``reason`` says which).
    Each item: ``claim``, ``where`` (:data:`minirt.paper.CLAIM_SOURCES`), ``env``, ``delta``, ``pair``,
    ``here`` (the word), ``paper`` (the same word for the paper's own numbers, or :data:`NOT_TESTED` where the
    pair is out of the family), ``reason``."""
    from . import paper as paper_module

    out = []
    for v, claim, upper, lower, sign in claim_pairs(verdicts, claims):
        verdict = v["p_here_holm"] is not None
        out.append(dict(claim=claim, where=paper_module.CLAIM_SOURCES.get(claim, ""), env=v["env"],
                        delta=str(v["delta"]), pair=f"{upper} against {lower}",
                        here=REPRODUCED[sign * v["here"]] if verdict else REPRODUCED[0],
                        paper=REPRODUCED[sign * v["paper"]] if v["p_paper_holm"] is not None else NOT_TESTED,
                        reason="" if verdict else v["verdict"]))
    return out


def findings_table(verdicts: list[dict], claims=None):
    """:func:`findings` as a :class:`minirt.results.Table`: one row per claim and environment, whether our
    runs reproduce it (and whether the paper's own numbers decide it, by the same test)."""
    from .results import Table

    body = [(f["claim"], short_env(f["env"]), f["delta"], f["here"] + (f" ({f['reason']})" if f["reason"] else ""),
             f["paper"]) for f in findings(verdicts, claims)]
    return Table(("the paper's claim", "env", "δ", "reproduced here", "on the paper's numbers"), body,
                 caption=f"each claim through {ORDERING_TEST}; every pair of the stored sweeps one family "
                 f"({FAMILY_CORRECTION}); cannot tell: the seeds do not decide the order at this budget, or the "
                 "pair is no verdict here (its runs' code differs), and then out of the family on both sides "
                 "(not tested on the paper's numbers either)")


RUN_CODE_EXCLUDED = ("minirt/__main__.py", "minirt/audit.py", "minirt/bench.py", "minirt/compare.py",
                     "minirt/paper.py", "minirt/plotting.py", "minirt/provenance.py", "minirt/results.py",
                     "minirt/speedup.py")
"""The modules of minirt that a training run does not execute (the command line, the audit, benchmarks,
analysis, figures, provenance records), left out of :func:`run_code_fingerprint`."""

RUN_CODE_PACKAGES = ("torch", "numpy", "gymnasium", "mujoco", "minigrid", "minatar")
"""The pinned packages (``requirements.txt``) whose versions a run's numbers depend on."""


def _without_docstrings(tree):
    import ast

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


def run_code_fingerprint(sources: dict, requirements: str = "") -> str:
    """A fingerprint of the code a training run executes: ``sources`` maps each path of minirt
    (``"minirt/rl/ppo.py"``) to its text; the modules of :data:`RUN_CODE_EXCLUDED` and anything but
    ``.py`` files are left out, and each module counts by its syntax tree without docstrings and
    comments, so that prose changes keep it; the pins of :data:`RUN_CODE_PACKAGES` in
    ``requirements`` count too. Two commits with the same fingerprint run the same code; different
    fingerprints say the code differs somewhere in those modules, not that a given run changes
    (a conservative test: a change a run never reaches counts). 12 hex digits."""
    import ast
    import hashlib
    import re

    digest = hashlib.sha256()
    for path in sorted(sources):
        if not path.endswith(".py") or path in RUN_CODE_EXCLUDED:
            continue
        digest.update(path.encode() + b"\0")
        digest.update(ast.dump(_without_docstrings(ast.parse(sources[path]))).encode() + b"\0")
    pins = sorted(line.strip().lower() for line in requirements.splitlines()
                  if re.match(rf"^({'|'.join(RUN_CODE_PACKAGES)})==", line.strip(), re.IGNORECASE))
    digest.update("\n".join(pins).encode())
    return digest.hexdigest()[:12]


def code_versions(rows: list[dict], fingerprints: dict) -> set:
    """The run-code fingerprints (:func:`run_code_fingerprint`) of the commits that made summary
    ``rows`` (their ``minirt_commit``, a space-separated list, ``-dirty`` for a checkout with
    uncommitted changes); ``fingerprints`` maps commits to them (:func:`minirt.results.load_run_code`).
    A commit it lacks, and every ``-dirty`` one (its changes are not on record), counts as a version
    of its own; rows without ``minirt_commit`` (made by hand) add none."""
    out = set()
    for row in rows:
        for commit in str(row.get("minirt_commit") or "").split():
            known = fingerprints.get(commit) if not commit.endswith("-dirty") else None
            out.add(known if known else f"unknown:{commit}")
    return out


def code_note(rows: list[dict], fingerprints: dict | None = None) -> str:
    """What a page says of the code behind ``rows``: how many commits made them and how many versions
    of the run code those are (:func:`code_versions`; ``fingerprints`` by default the stored ones). A
    page that compares rows of several versions (``across_code=True``) prints it beside them."""
    if fingerprints is None:
        from .results import load_run_code

        fingerprints = load_run_code()
    commits = sorted({c for r in rows for c in str(r.get("minirt_commit") or "").split()})
    versions = code_versions(rows, fingerprints)
    text = f"{len(commits)} commit{'s' * (len(commits) != 1)}, {len(versions)} version{'s' * (len(versions) != 1)} of the run code"
    if len(versions) > 1:
        text += ": a pair across versions compares code as well as variants"
    return text


def exact_verdicts(items: list[dict], alpha: float = ALPHA) -> list[dict]:
    """Learned values against exact ones as one family: each item has ``mean``, ``se`` and ``n`` (over
    seeds) and ``exact``; each is copied with ``p`` (:func:`versus_exact`, :data:`EXACT_TEST`), ``p_holm``
    (Holm over the items, :func:`holm`) and ``verdict`` on the adjusted p: ``"below"``, ``"above"`` or
    ``"undecided"``."""
    singles = [versus_exact(i["mean"], i["se"], i["n"], i["exact"], alpha)[0] for i in items]
    out = []
    for item, p, q in zip(items, singles, holm(singles)):
        verdict = "undecided" if q >= alpha else ("below" if item["mean"] < item["exact"] else "above")
        out.append(dict(item, p=p, p_holm=q, verdict=verdict))
    return out


def verdict_tally(items: list[dict], group: str, measurement=None) -> dict:
    """``{group value: {verdict: (items, distinct measurements)}}`` for items with ``verdict`` and the key
    ``group`` (e.g. the kind of actor). ``measurement(item)`` names what was measured (e.g. each seed's
    evaluation): items that measured the same thing (the same greedy policy on the same episodes, in two
    configurations) count as one measurement; without it every item is one."""
    out: dict = {}
    for item in items:
        out.setdefault(item[group], {}).setdefault(item["verdict"], []).append(item)
    key = measurement or id
    return {g: {v: (len(these), len({key(i) for i in these})) for v, these in sorted(by.items())}
            for g, by in out.items()}


def input_ages(cfg, deepest: bool = False) -> dict:
    """``{age in env steps: probability}`` (exact) of the freshest input of a run's MLP actor, or with
    ``deepest`` of its deepest path's (a skip net's deepest path is the vanilla net's only one):
    :func:`minirt.regret.age_distribution` of the run's layers (a PPO run's ``mlp_layers``, a SAC run's
    ``num_layers``), delta, skip and agent. A CNN actor's depth is not one of its settings: refused."""
    from .regret import age_distribution

    if hasattr(cfg, "num_layers"):
        layers = cfg.num_layers
    elif getattr(cfg, "net", "mlp") in ("mlp", "auto") and hasattr(cfg, "mlp_layers"):
        layers = cfg.mlp_layers
    else:
        raise ValueError(f"cfg must be a run config of an MLP actor (net 'mlp' or 'auto', or SAC's); "
                         f"got net {getattr(cfg, 'net', None)!r}")
    return age_distribution(layers, cfg.delta, "none" if deepest else cfg.skip, cfg.agent)


def age_text(ages: dict) -> str:
    """An age distribution of :func:`input_ages` as a table gives it: ``"3"`` for one age, ``"2-3"`` for
    the range of several."""
    if not ages:
        raise ValueError("ages is empty: an age distribution has at least one age")
    low, high = min(ages), max(ages)
    return str(low) if low == high else f"{low}-{high}"


def actor_kind(cfg) -> str:
    """:func:`family` of a run config, the undelayed agent named ``"instantaneous"`` (it waits for
    its whole pass, as the toy and CartPole chapters call it): ``"vanilla"``, ``"skip"``, ..."""
    kind = family(cfg)
    return "instantaneous" if kind == "undelayed" else kind


def run_rows(*names: str, results_dir=None, key: str = "eval_return") -> list[dict]:
    """The summary rows of the sweeps ``names`` of MLP actors (PPO's or SAC's), each with what the
    chapters set it beside: ``row`` (the summary row), ``cfg`` (its run config), ``actor``
    (:func:`actor_kind`), ``mean``, ``se`` and ``n`` (``key``'s mean and SE over the ``n`` seeds, as in
    :func:`stats`), ``fresh`` and ``deep`` (:func:`input_ages` of the freshest input and of the deepest
    path) and ``mean_age`` (the mean of ``fresh``, in env steps)."""
    from .results import load_results, run_configs

    configs = run_configs(*names, results_dir=results_dir)
    items = []
    for name in names:
        for row in load_results(name, results_dir):
            cfg = config_of(configs, row)
            fresh = input_ages(cfg)
            mean, se, n = stats(row, key)
            items.append(dict(row=row, cfg=cfg, actor=actor_kind(cfg), mean=mean, se=se, n=n, fresh=fresh,
                              deep=input_ages(cfg, deepest=True),
                              mean_age=float(sum(age * p for age, p in fresh.items()))))
    return items


def exact_rows(name: str, results_dir=None, alpha: float = ALPHA) -> list[dict]:
    """The rows of a toy sweep ``name`` (a ``minirt/...`` env of :data:`minirt.envs.TOY_ENVS`), each set
    against the exact best of its architecture and timing, the rows one family (:func:`exact_verdicts`,
    Holm). Each item is :func:`run_rows`' with ``mean`` and ``se`` per env step (the evaluation return
    over the episode length), and ``exact`` (the best gain per env step of a policy memoryless on the
    freshest input, :func:`minirt.regret.random_delay_gain`), ``transient`` (the oldest input age over the
    episode length: how much the first steps of an episode, before any input arrives, can move the
    mean), ``path_values`` (``[k]``: the exact best acting on the input ``k`` ticks back, ``k = 0 ..
    layers``), ``nearest_path`` (the ``k`` whose value is nearest the learned mean), and ``p``,
    ``p_holm``, ``verdict``."""
    from .envs import TOY_ENVS, toy_model
    from .regret import random_delay_gain
    from .timing import Timing

    items = []
    for item in run_rows(name, results_dir=results_dir):
        env_id = item["row"]["env_id"]
        if env_id not in TOY_ENVS:
            raise ValueError(f"sweep {name!r} runs {env_id!r}; exact_rows takes the toy envs {sorted(TOY_ENVS)}")
        mdp, episode, cfg = toy_model(env_id), TOY_ENVS[env_id]["episode_steps"], item["cfg"]
        ticks = Timing.pipelined(cfg.delta, cfg.mlp_layers).tick_lengths
        paths = [random_delay_gain(mdp, ticks.age(k)) for k in range(cfg.mlp_layers + 1)]
        mean = item["mean"] / episode
        items.append(dict(item, exact=random_delay_gain(mdp, item["fresh"]), mean=mean, se=item["se"] / episode,
                          transient=max(item["fresh"]) / episode, path_values=paths,
                          nearest_path=min(range(len(paths)), key=lambda k: abs(paths[k] - mean))))
    return exact_verdicts(items, alpha)


def exact_table(items: list[dict], caption: str):
    """The items of :func:`exact_rows` as a :class:`minirt.results.Table`, one row each in the order
    given: actor, N, δ, the exact best, the learned value (mean ± SE), the nearest path, the bound on
    the first steps, the single and the Holm-adjusted p, and the verdict. ``caption`` names the test."""
    from .results import Table, pm

    if not items:
        raise ValueError("items is empty: there is no row to show")
    body = [(i["actor"], str(i["cfg"].mlp_layers), i["row"]["delta"].replace(",", ", "),  # a tick law wraps at its commas
             f"{i['exact']:.4f}", pm(i["mean"], i["se"], 4), str(i["nearest_path"]), f"{i['transient']:.4f}",
             f"{i['p']:.2g}", f"{i['p_holm']:.2g}", i["verdict"]) for i in items]
    return Table(("actor", "N", "δ", "exact best", "learned", "nearest path", "first steps ≤", "p", "p, Holm",
                  "verdict"), body, caption=caption, numeric=(1, 3, 4, 5, 6, 7, 8))


def steps_text(rows: list[dict]) -> str:
    """The agent steps that summary rows ran, as a caption gives them: ``"59,904"``, or
    ``"59,904/100,352"`` for several."""
    return "/".join(f"{n:,}" for n in sorted({r["steps"] for r in rows}))


def run_label(item: dict) -> str:
    """An item of :func:`run_rows` named as a sentence names it: ``"skip N=3 δ=1/2"``."""
    return f"{item['actor']} N={item['cfg'].mlp_layers} δ={item['row']['delta']}"


def equal_age_pairs(items: list[dict], alpha: float = ALPHA, across_code: bool = False,
                    fingerprints: dict | None = None) -> tuple[dict, list[dict], list[tuple]]:
    """The items of :func:`run_rows` grouped by the age distribution of their freshest input, and every
    pair within a group tested (:func:`pair`, labelled :func:`run_label`, with ``rows=(a, b)``), all
    the pairs one family (:func:`family_verdicts`, Holm). A pair whose runs' per-seed training returns
    are equal seed for seed ran the same computation twice (two configurations that build the same
    net): it is no evidence either way and stays out of the tests. A pair of runs made by code that
    differs is no verdict (``"code differs"``, out of the family) unless ``across_code`` declares it
    (``fingerprints`` as in :func:`ordering_verdicts`). Returns ``(groups, tested, same)``:
    ``{ages as sorted (age, p) pairs: items}``, the tested pairs, and the ``(a, b)`` pairs of the same
    runs."""
    if fingerprints is None and not across_code:
        from .results import load_run_code

        fingerprints = load_run_code()
    groups: dict = {}
    for item in items:
        groups.setdefault(tuple(sorted(item["fresh"].items())), []).append(item)
    tested, same = [], []
    for members in groups.values():
        for a, b in itertools.combinations(members, 2):
            if a["row"]["final_returns"] == b["row"]["final_returns"]:
                same.append((a, b))
                continue
            item = pair((a["mean"], a["se"], a["n"]), (b["mean"], b["se"], b["n"]), alpha=alpha,
                        a=run_label(a), b=run_label(b), rows=(a, b))
            if not across_code and len(code_versions([a["row"], b["row"]], fingerprints)) > 1:
                item = code_differs(item)
            tested.append(item)
    return groups, family_verdicts(tested, alpha), same


def normalised_scores(groups, default_layers: int = 3, results_dir=None) -> tuple[list[dict], list[dict]]:
    """:func:`normalised` over groups of sweeps: each group (a list of sweep names whose sweeps share
    their undelayed agent, e.g. a sweep and its ablations) is normalised on its own, at the paper's
    default depth only (rows of SAC actors with ``num_layers`` other than ``default_layers`` are left
    out; PPO's nets have no such setting). Returns ``(items, rows)``: the items of :func:`normalised`,
    each with ``table`` = ``(the group's first sweep, env_id, delta)``, as :func:`average_by_family`
    counts tables, and the summary rows they came from."""
    from .results import run_configs, summary_rows

    items, rows = [], []
    for names in groups:
        names = list(names)
        if not names:
            raise ValueError("groups must each name at least one sweep")
        configs = run_configs(*names, results_dir=results_dir)
        these = [r for r in summary_rows(*names, results_dir=results_dir)
                 if getattr(config_of(configs, r), "num_layers", default_layers) == default_layers]
        items += [dict(i, table=(names[0], i["env_id"], i["delta"])) for i in normalised(these, configs)]
        rows += these
    return items, rows


def statement_verdicts(rows: list[dict], statements, envs=None, names: dict | None = None, alpha: float = ALPHA,
                       across_code: bool = False, fingerprints: dict | None = None) -> list[dict]:
    """The paper's statements about its variants, each as an order of two rows, tested here and on the
    paper's numbers, one family (:func:`family_verdicts`, Holm; ours and the paper's corrected apart).

    ``rows`` come from :func:`minirt.results.with_paper`. ``statements`` is ``{where: (a, b)}``
    or ``{where: (a, b, stated)}``: ``where`` names the paper's place (e.g. ``"appendix C, degrades the
    skip"``), ``a`` and ``b`` variants, and ``stated`` the order the paper states in words (+1, -1, 0)
    where its table lacks one of the two rows (then the stated order stands, :func:`pair`). Each is tested
    at every (env, delta) of the rows (envs in the order of ``envs`` where given, only those), on the metric
    of :func:`metric`. A pair
    whose runs had budgets apart is no verdict (``"budgets differ"``), nor one made by code that differs,
    unless ``across_code`` declares it (``fingerprints`` and the rule as in :func:`ordering_verdicts`).
    Each item: :func:`pair`'s, labelled ``env``, ``delta``, ``where``, ``a`` and ``b`` (a variant's short name from
    ``names``, ``{variant: name}``, where it has one)."""
    if not isinstance(statements, dict) or not statements or any(
            not isinstance(s, tuple) or len(s) not in (2, 3) for s in statements.values()):
        raise ValueError("statements must be a non-empty dict {where: (a, b)} or {where: (a, b, stated)}")
    if fingerprints is None and not across_code:
        from .results import load_run_code

        fingerprints = load_run_code()
    by = {(r["env_id"], r["delta"], r["variant"]): r for r in rows}
    tables = list(dict.fromkeys((r["env_id"], r["delta"]) for r in rows))
    if envs is not None:
        envs = list(envs)
        tables = [(e, d) for e in envs for e2, d in tables if e2 == e]
    items = []
    for env, delta in tables:
        key = metric(env)
        for where, (a, b, *stated) in statements.items():
            missing = [v for v in (a, b) if (env, delta, v) not in by]
            if missing:
                raise ValueError(f"rows have no variant {missing[0]!r} on {env} at delta {delta}; the variants "
                                 f"there: {sorted(v for e, d, v in by if (e, d) == (env, delta))}")
            ra, rb = by[env, delta, a], by[env, delta, b]
            there = (paper_stats(ra), paper_stats(rb))
            both = None not in there
            item = pair(stats(ra, key), stats(rb, key), *(there if both else (None, None)),
                        stated=None if both else (stated or [None])[0], alpha=alpha, env=env, delta=delta,
                        a=(names or {}).get(a, a), b=(names or {}).get(b, b), where=where)
            if budgets_differ(ra, rb):
                item = dict(item, verdict="budgets differ")
            elif not across_code and len(code_versions([ra, rb], fingerprints)) > 1:
                item = code_differs(item)
            items.append(item)
    return family_verdicts(items, alpha)


def sweep_verdicts(stored: dict, alpha: float = ALPHA) -> list[dict]:
    """Every pair of every sweep's rows that the paper also reports (:func:`ordering_verdicts`, each item
    labelled ``summary`` with its sweep's name), all of them one family (:func:`family_verdicts`: ours and
    the paper's each corrected by Holm apart; pairs of unequal budgets or differing code stay out).
    ``stored`` is ``{sweep name: its with_paper rows}``, e.g. :func:`minirt.results.overview`'s first
    value."""
    return family_verdicts([dict(v, summary=name) for name, rows in stored.items()
                            for v in ordering_verdicts(rows, alpha)], alpha)


def verdict_count_table(verdicts: list[dict], alpha: float = ALPHA):
    """The items of :func:`sweep_verdicts` counted per sweep as a :class:`minirt.results.Table`: its pairs,
    those with budgets apart or differing code (no verdict), agree, disagree and undecided (on the
    adjusted p-values), and how many of our pairs the single test (unadjusted p below ``alpha``) would
    decide."""
    from .results import Table

    names = list(dict.fromkeys(v["summary"] for v in verdicts))
    body = []
    for name in names:
        these = [v for v in verdicts if v["summary"] == name]
        count = lambda verdict: str(sum(v["verdict"] == verdict for v in these))  # noqa: E731
        body.append((name, str(len(these)), *map(count, NO_VERDICT + VERDICTS),
                     str(sum(v["p_here"] < alpha for v in these))))
    n_family = sum(v["p_here_holm"] is not None for v in verdicts)
    return Table(("summary", "pairs", *NO_VERDICT, *VERDICTS, "decided alone"), body,
                 caption=f"test: {ORDERING_TEST}; one family of the {n_family} pairs with equal budgets and code, "
                 f"{FAMILY_CORRECTION}; agree, disagree, undecided: on the adjusted p-values; decided alone: our "
                 "pairs with an unadjusted p below alpha", numeric=tuple(range(1, 8)))


def leaders_table(stored: dict):
    """:func:`leaders` of every sweep of ``stored`` (``{name: with_paper rows}``) as a
    :class:`minirt.results.Table`: env, delta, the best variant by the mean here and in the paper."""
    from .results import Table

    return Table(("env", "δ", "best mean here", "best mean in the paper"),
                 [(env, str(delta), here, there) for rows in stored.values()
                  for (env, delta), (here, there) in leaders(rows).items()],
                 caption="the leader of each environment, among the variants the paper reports")


def disagreement_table(verdicts: list[dict], alpha: float = ALPHA):
    """The pairs of :func:`sweep_verdicts` that disagree with the paper, and those kept out of the family
    (budgets or code apart) that their single test would decide, as a :class:`minirt.results.Table` (the
    higher and the lower variant here, the p-values, the verdict), or None where there is none."""
    from .results import Table

    body = []
    for v in verdicts:
        if v["verdict"] == "disagree" or (v["p_here_holm"] is None and v["p_here"] < alpha):
            above, below = (v["a"], v["b"]) if v["means_here"][0] > v["means_here"][1] else (v["b"], v["a"])
            body.append((v["env"], above, below, f"{v['p_here']:.3f}",
                         "-" if v["p_here_holm"] is None else f"{v['p_here_holm']:.3f}", v["verdict"]))
    if not body:
        return None
    return Table(("env", "higher here", "lower here", "p", "p, Holm", "verdict"), body,
                 caption="the pairs that disagree with the paper, and those set out of the family that their "
                 "single test would decide", numeric=("p", "p, Holm"))
