"""minirt.compare by hand: Holm's correction, the paired test, the paper's normalisation, budgets."""
import math
from types import SimpleNamespace

import pytest

from minirt import compare, paper, results


def test_holm_by_hand():
    # sorted 0.01 < 0.03 < 0.04: 3 x 0.01 = 0.03, 2 x 0.03 = 0.06, max(0.06, 1 x 0.04) = 0.06
    assert compare.holm([0.04, 0.01, 0.03]) == pytest.approx([0.06, 0.03, 0.06])
    assert compare.holm([]) == [] and compare.holm([0.5]) == [0.5]
    assert compare.holm([0.9, 0.8]) == [1.0, 1.0]  # 2 x 0.8 = 1.6, capped at 1; kept monotone
    for bad in ([float("nan")], [1.5], [-0.1]):
        with pytest.raises(ValueError, match="p_values must lie in"):
            compare.holm(bad)


def test_two_single_tests_that_holm_does_not_keep():
    # the two MinAtar pairs the chapter once counted as disagreeing, p = 0.034 and 0.012 among 22 pairs
    adjusted = compare.holm([0.034, 0.012] + [0.5] * 20)
    assert adjusted[1] == pytest.approx(22 * 0.012) and adjusted[0] == pytest.approx(21 * 0.034)
    assert min(adjusted) > compare.ALPHA


def test_paired_order_by_hand():
    from scipy import stats

    a, b = [1.0, 2.0, 3.0], [0.0, 1.5, 2.2]  # differences 1, 0.5, 0.8
    d = [1.0, 0.5, 0.8]
    mean, sd = sum(d) / 3, math.sqrt(sum((x - sum(d) / 3) ** 2 for x in d) / 2)
    p = 2 * stats.t.sf(mean / (sd / math.sqrt(3)), 2)
    assert compare.paired_order(a, b) == (1, pytest.approx(p))
    assert compare.paired_order(b, a)[0] == -1
    # the same episodes shift every seed alike: a paired test decides what Welch's cannot
    shifted = [x + 0.01 for x in [0.2, 0.5, 0.9]]
    assert compare.paired_order(shifted, [0.2, 0.5, 0.9]) == (1, 0.0)
    assert compare.paired_order([0.2, 0.5], [0.2, 0.5]) == (0, 1.0)
    se = lambda v: math.sqrt(sum((x - sum(v) / 3) ** 2 for x in v) / 2 / 3)  # noqa: E731
    assert compare.welch(sum(shifted) / 3, se(shifted), 3, 0.5333333, se([0.2, 0.5, 0.9]), 3) > 0.9
    with pytest.raises(ValueError, match="pair seed by seed"):
        compare.paired_order([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match="at least 2 seeds"):
        compare.paired_order([1], [2])
    with pytest.raises(ValueError, match="finite"):
        compare.paired_order([1, float("nan")], [2, 3])


def cfg(**kw):
    base = dict(agent="pipelined", skip="none", last_actions=0, last_actions_input="observation", frames=1,
                lstm=False)
    return SimpleNamespace(**{**base, **kw})


def hopper(variant, delta, mean, se=0.0):
    return {"env_id": "Hopper-v4", "variant": variant, "delta": delta, "eval_return_mean": mean, "eval_return_se": se}


def test_the_paper_normalises_by_the_undelayed_agent_without_delay():
    # the paper divides every delta by SAC without delay (table 8's single SAC row); dividing by the
    # undelayed agent at the same delta (SAC-repeat-4) gives 1.6 here instead of the paper's 0.8
    configs = {("SAC", "1"): cfg(agent="instantaneous"), ("SAC", "4"): cfg(agent="instantaneous"),
               ("pfo", "4"): cfg(skip="proj-from-obs"), ("pta", "4"): cfg(skip="proj-to-action"),
               ("three layers", "4"): cfg()}
    rows = [hopper("SAC", "1", 100.0, 10.0), hopper("SAC", "4", 50.0), hopper("pfo", "4", 80.0),
            hopper("pta", "4", 90.0), hopper("three layers", "4", 40.0)]
    items = {i["variant"]: i for i in compare.normalised(rows, configs)}
    assert set(items) == {"pfo", "three layers"}  # no undelayed rows, no skip but MuJoCo's default
    assert items["pfo"]["mean"] == pytest.approx(0.8) and items["pfo"]["se"] == pytest.approx(0.08)
    assert items["three layers"]["mean"] == pytest.approx(0.4)
    every = {i["variant"] for i in compare.normalised(rows, configs, every_skip=True)}
    assert every == {"pfo", "pta", "three layers"}
    # without the delta-1 baseline there is no score; two of them are refused
    assert compare.normalised(rows[1:], configs) == []
    with pytest.raises(ValueError, match="2 undelayed agents at delta 1"):
        compare.normalised(rows + [dict(rows[0], variant="SAC again")], {**configs, ("SAC again", "1"): configs["SAC", "1"]})
    assert paper.default_skip("MinAtar/Breakout-v0") == "proj-to-action-res" and paper.default_skip("A-v0") is None


def summary(variant, mean, se, env_steps, env="MinAtar/Breakout-v0"):
    return dict(env_id=env, variant=variant, delta="1", n_seeds=3, steps=499712, env_steps=env_steps,
                final_return_mean=mean, final_return_se=se, eval_return_mean=float("nan"),
                eval_return_se=float("nan"))


def test_pairs_of_unequal_budgets_are_no_verdict_and_stay_out_of_the_family():
    rows = results.with_paper([summary("PPO", 5.3, 0.2, 499712), summary("Sequential CNN w/ aug", 6.5, 0.3, 2415129),
                               summary("CNN", 6.0, 0.3, 499712)])
    verdicts = {(v["a"], v["b"]): v for v in compare.ordering_verdicts(rows)}
    seq = verdicts["PPO", "Sequential CNN w/ aug"]
    assert seq["verdict"] == "budgets differ" and seq["budgets"] == (499712, 2415129)
    assert compare.budgets_differ(summary("a", 0, 0, 57992), summary("b", 0, 0, 57772)) is False  # delta > 1 ends
    family = compare.family_verdicts(list(verdicts.values()))
    tested = [v for v in family if v["verdict"] != "budgets differ"]
    assert [(v["a"], v["b"]) for v in tested] == [("PPO", "CNN")]  # the sequential agent's pairs are out
    assert tested[0]["p_here_holm"] == tested[0]["p_here"]          # a family of one
    assert [v["p_here_holm"] for v in family if v["verdict"] == "budgets differ"] == [None, None]


def test_family_verdicts_decide_on_the_adjusted_p_values():
    def item(p_here, p_paper, here=(2.0, 1.0), there=(2.0, 1.0)):
        return dict(p_here=p_here, p_paper=p_paper, here=1, paper=1, verdict="agree", means_here=here,
                    means_paper=there)

    # alone each is decided (p < 0.05); as a family of 3, Holm keeps the first only (0.01 x 3 = 0.03)
    family = compare.family_verdicts([item(0.01, 0.001), item(0.04, 0.001, here=(1.0, 2.0)), item(0.5, 0.5)])
    assert [v["here"] for v in family] == [1, 0, 0] and [v["paper"] for v in family] == [1, 1, 0]
    assert [v["verdict"] for v in family] == ["agree", "undecided", "undecided"]
    assert family[1]["p_here"] == 0.04 and family[1]["p_here_holm"] == pytest.approx(0.08)
    # a decided pair whose orders differ disagrees
    opposite = compare.family_verdicts([item(0.001, 0.001, here=(1.0, 2.0))])
    assert opposite[0]["verdict"] == "disagree"


def test_every_paper_row_a_stored_sweep_runs_is_kept():
    # each (env, variant, delta) of the stored sweeps on the paper's tasks: a paper row, or a named reason
    from pathlib import Path

    from minirt import sweep

    not_in_the_tables = {
        "exact aug": "MuJoCo and MiniGrid: the tables have no actions fed to the actor (chapter 3's variant)",
        "layers w/ proj-from-obs & aug, bf16": "a precision of minirt's", "four layers": "figure 10 only",
        "six layers": "figure 10 only", "CNN w/ all": "table 1 only (normalised, per domain)",
        "CNN w/ proj-": "table 1 only", "& aug": "MinAtar: minirt's appended action (the paper's is exact aug)",
    }
    root = Path(__file__).resolve().parents[1]
    kept = {(r["env_id"], r["variant"], r["delta"]) for r in paper.paper_results()}
    used = set()
    for path in sorted((root / "configs").glob("*.yaml")):
        if not (root / "results" / f"{path.stem}.csv").exists():
            continue
        for run in sweep.expand(sweep.load_sweep(path)):
            if paper.domain(run.env_id) == "other":
                continue
            key = (run.env_id, run.variant, str(run.delta))
            if key in kept:
                used.add(key)
                continue
            reasons = [why for part, why in not_in_the_tables.items() if part in run.variant]
            if run.variant == "CNN w/ skip & aug" and run.env_id.startswith("MinAtar"):
                reasons = ["MinAtar: minirt's appended action"]
            assert reasons or (run.variant == "SAC" and str(run.delta) == "4"), f"no paper row for {key}"
    assert used == kept  # and no row that no stored sweep runs
