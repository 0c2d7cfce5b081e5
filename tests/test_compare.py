"""minirt.compare by hand: Holm's correction, the paired test, the paper's normalisation, budgets."""
import math
from fractions import Fraction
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
                minirt_commit="aaaaaaaaaaaa",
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


def test_a_pair_the_paper_states_without_numbers_keeps_its_stated_order():
    # ours: 10 +- 1 against 5 +- 1 over 5 seeds, decided; the paper states "no difference" (0) in words
    stated = compare.pair((10.0, 1.0, 5), (5.0, 1.0, 5), stated=0, a="N=4", b="N=3", where="figure 10")
    assert stated["here"] == 1 and stated["p_paper"] is None and stated["paper"] == 0
    assert stated["verdict"] == "undecided" and stated["where"] == "figure 10" and stated["a"] == "N=4"
    silent = compare.pair((10.0, 1.0, 5), (5.0, 1.0, 5), a="x", b="y")
    assert silent["paper"] is None and silent["verdict"] == "-"
    tested = compare.pair((1.0, 0.1, 3), (2.0, 0.1, 3), (5.0, 0.1, 10), (1.0, 0.1, 10), a="x", b="y")
    assert (tested["here"], tested["paper"], tested["verdict"]) == (-1, 1, "disagree")
    # in a family, the stated pair stays out of the paper's correction: the tested one is a family of one
    family = compare.family_verdicts([stated, silent, tested])
    assert [v["p_paper_holm"] for v in family] == [None, None, tested["p_paper"]]
    assert [v["paper"] for v in family] == [0, None, 1] and family[1]["verdict"] == "-"
    # Holm over our three: the tested pair's p is the least (x 3), the two equal ones next (x 2, then x 1,
    # kept monotone: both 2 p)
    assert tested["p_here"] < stated["p_here"] == silent["p_here"]
    assert [v["p_here_holm"] for v in family] == pytest.approx([2 * stated["p_here"]] * 2 + [3 * tested["p_here"]])
    with pytest.raises(ValueError, match="both be given"):
        compare.pair((1.0, 0.1, 3), (2.0, 0.1, 3), (5.0, 0.1, 10))
    with pytest.raises(ValueError, match="stated must be"):
        compare.pair((1.0, 0.1, 3), (2.0, 0.1, 3), stated=2)


def test_decision_text_and_the_verdict_table():
    assert compare.decision_text(1, 0.0114, 0.0342) == "above (p = 0.011, Holm 0.034)"
    assert compare.decision_text(0, 0.47) == "undecided (p = 0.47)"
    assert compare.decision_text(0, None) == "undecided (stated)" and compare.decision_text(None, None) == "-"
    assert compare.decision_text(-1, 0.01, words={1: "ahead", -1: "behind", 0: "tied"}) == "behind (p = 0.01)"
    with pytest.raises(ValueError, match="words must name"):
        compare.decision_text(1, 0.1, words={1: "up"})
    items = compare.family_verdicts([
        compare.pair((10.0, 1.0, 5), (5.0, 1.0, 5), (2.0, 0.1, 3), (1.0, 0.1, 3), a="a1", b="b1", env="MiniGrid-Empty-5x5-v0"),
        compare.pair((1.0, 1.0, 5), (1.0, 1.0, 5), stated=1, a="a2", b="b2", env="MinAtar/Breakout-v0", where="fig. 6"),
    ])
    table = compare.verdict_table(items, caption="c", extra=(("the paper says", "where"),))
    assert table.header == ("env", "a", "b", "the paper says", "paper: a vs b", "here: a vs b", "verdict")
    assert [row[0] for row in table.body] == ["Empty-5x5", "Breakout"]
    assert table.body[1][3:] == ("fig. 6", "above (stated)", "undecided (p = 1, Holm 1)", "undecided")
    one_env = compare.verdict_table(items[:1], caption="c", extra=())
    assert one_env.header[0] == "a"  # one env: named by the caption, not a column
    assert compare.verdict_counts(items) == [
        "Empty-5x5: 1 pairs: agree 1, disagree 0, undecided 0",
        "Breakout: 1 pairs: agree 0, disagree 0, undecided 1",
        "all: 2 pairs: agree 1, disagree 0, undecided 1",
    ]
    with pytest.raises(ValueError, match="no pair"):
        compare.verdict_table([], caption="c")


def test_pairs_with_an_lstm_are_one_family():
    rows = results.with_paper([
        summary("CNN", 6.0, 0.1, 499712, "MinAtar/SpaceInvaders-v0"),
        summary("LSTM", 5.0, 0.1, 499712, "MinAtar/SpaceInvaders-v0"),
        summary("CNN w/ skip", 6.5, 0.1, 499712, "MinAtar/SpaceInvaders-v0"),
    ])
    verdicts = compare.pairs_with(rows, {"LSTM"})
    assert {(v["a"], v["b"]) for v in verdicts} == {("CNN", "LSTM"), ("LSTM", "CNN w/ skip")}  # in row order
    singles = sorted(v["p_here"] for v in verdicts)
    assert sorted(v["p_here_holm"] for v in verdicts) == pytest.approx([2 * singles[0], max(2 * singles[0], singles[1])])


def test_plain_skips_and_the_skip_ablation_by_hand():
    assert compare.plain_skip(cfg(agent="instantaneous")) == "undelayed"
    assert compare.plain_skip(cfg(skip="proj-to-action")) == "proj-to-action" and compare.plain_skip(cfg()) == "none"
    assert compare.plain_skip(cfg(lstm=True)) is None and compare.plain_skip(cfg(frames=4)) is None
    assert compare.plain_skip(cfg(skip="all", last_actions=1)) is None

    def grid(variant, mean, env):
        return dict(summary(variant, mean, 0.0, 49152, env), steps=49152)

    envs = ("MiniGrid-Empty-Random-5x5-v0", "MiniGrid-DoorKey-5x5-v0")
    configs = {("PPO", "1"): cfg(agent="instantaneous"), ("CNN", "1"): cfg(),
               ("pta", "1"): cfg(skip="proj-to-action"), ("pfo", "1"): cfg(skip="proj-from-obs"),
               ("lstm", "1"): cfg(lstm=True)}
    rows = [grid("PPO", 1.0, envs[0]), grid("PPO", 0.5, envs[1]), grid("CNN", 0.5, envs[0]), grid("CNN", 0.1, envs[1]),
            grid("pta", 0.8, envs[0]), grid("pta", 0.3, envs[1]), grid("pfo", 0.6, envs[0]), grid("pfo", 0.2, envs[1]),
            grid("lstm", 0.9, envs[0]), grid("lstm", 0.4, envs[1])]
    table, averaged, seeds, versions = compare.skip_ablation("MiniGrid", rows, configs)
    assert versions == {k: {"unknown:aaaaaaaaaaaa"} for k in ("none", "proj-from-obs", "proj-to-action", "undelayed")}
    # pta: (0.8 / 1.0 + 0.3 / 0.5) / 2 = 0.7; pfo: (0.6 + 0.4) / 2 = 0.5; CNN: (0.5 + 0.2) / 2 = 0.35; no LSTM
    assert averaged == {"none": pytest.approx((0.35, 0.0)), "proj-from-obs": pytest.approx((0.5, 0.0)),
                        "proj-to-action": pytest.approx((0.7, 0.0))}
    assert seeds == 3 and [row[0] for row in table.body] == ["none", "proj-from-obs", "proj-to-action"]
    assert table.body[2][-1] == "0.950 ± 0.002"  # the paper's table 1, MiniGrid
    pairs, verdicts = compare.skip_pairs("MiniGrid", averaged, seeds, versions)
    assert [(v["a"], v["b"]) for v in verdicts] == [("proj-from-obs", "proj-to-action")]
    assert verdicts[0]["here"] == -1 and verdicts[0]["paper"] == -1 and verdicts[0]["verdict"] == "agree"
    # the undelayed agent that divides the scores ran other code: no verdict, unless declared
    apart = dict(versions, undelayed={"unknown:bbbbbbbbbbbb"})
    assert compare.skip_pairs("MiniGrid", averaged, seeds, apart)[1][0]["verdict"] == "code differs"
    assert compare.skip_pairs("MiniGrid", averaged, seeds, apart, across_code=True)[1][0]["verdict"] == "agree"
    returns = {"proj-from-obs": (0.5, 0.01, 3), "proj-to-action": (0.7, 0.01, 3)}   # the returns: no division
    assert compare.skip_pairs("MiniGrid", averaged, seeds, apart, returns=returns)[1][0]["verdict"] == "agree"
    with pytest.raises(ValueError, match="domain must be one of"):
        compare.skip_ablation("Atari", rows, configs)


def test_the_rows_of_a_paper_table():
    rows = [summary("PPO", 5.0, 0.5, 499712), summary("CNN w/ skip", 4.0, 0.5, 499712),
            summary("not in the paper", 1.0, 0.1, 499712)]
    configs = {("PPO", "1"): cfg(agent="instantaneous"), ("CNN w/ skip", "1"): cfg(skip="proj-to-action-res"),
               ("not in the paper", "1"): cfg()}
    table, kept = compare.paper_rows_table("MinAtar", "table 10", rows, configs, ["MinAtar/Breakout-v0"], digits=1)
    assert [r["variant"] for r in kept] == ["PPO", "CNN w/ skip"]
    assert table.header == ("variant", "kind (compare.family)", "here", "paper's table 10")
    assert table.body[1][:3] == ("CNN w/ skip", "skip", "4.0 ± 0.5") and "Breakout" in table.caption
    with pytest.raises(ValueError, match="no row on"):
        compare.paper_rows_table("MinAtar", "table 10", rows, configs, ["MinAtar/Asterix-v0"])
    assert compare.short_env("MiniGrid-DoorKey-5x5-v0") == "DoorKey-5x5" and compare.short_env("MinAtar/Breakout-v0") == "Breakout"


def test_run_configs_of_stored_sweeps():
    configs = results.run_configs("minigrid_small")
    assert ("PPO", "1") in configs and configs["PPO", "1"].agent == "instantaneous"
    with pytest.raises(ValueError, match="no sweep file"):
        results.run_configs("no_such_sweep")


def test_the_claim_table_orders_each_claim_from_its_upper_variant():
    rows = results.with_paper([summary("CNN", 6.0, 0.1, 499712), summary("CNN w/ skip", 8.0, 0.1, 499712),
                               summary("Sequential CNN w/ aug", 1.0, 0.1, 2415129)])
    verdicts = compare.family_verdicts(compare.ordering_verdicts(rows))
    claims = [("skip beats vanilla", "CNN w/ skip", "CNN"), ("never", "CNN", "Sequential CNN w/ aug")]
    table = compare.claim_table(verdicts, claims)
    by_claim = {row[2]: row for row in table.body}
    assert by_claim["skip beats vanilla"][3] == "CNN w/ skip against CNN"
    p = compare.welch(8.0, 0.1, 3, 6.0, 0.1, 3)   # 8 +- 0.1 over 6 +- 0.1; the only pair of equal budgets
    assert by_claim["skip beats vanilla"][4] == f"above (p = {p:.2g}, Holm {p:.2g})"
    assert by_claim["never"][4].startswith("no verdict (budgets differ")
    assert {c[1] for c in paper.ORDERING_CLAIMS} | {c[2] for c in paper.ORDERING_CLAIMS} <= {
        r["variant"] for r in paper.paper_results()}  # every claimed variant is a row of the paper's tables


def test_the_findings_table_answers_each_claim_as_the_reports_family_decides_it():
    """Two readings of the stored sweeps' family: the learner's yes / no / cannot tell (compare.findings) and
    the report's claim table, pair by pair, must say the same."""
    stored, _, _ = results.overview(("minigrid_small", "minatar_small", "mujoco_small", "mujoco_walker_small"))
    verdicts = compare.sweep_verdicts(stored)
    found, table = compare.findings(verdicts), compare.claim_table(verdicts)
    assert found and len(found) == len(table.body)
    words = {"above": "yes", "below": "no", "not told apart": "cannot tell", "no verdict": "cannot tell"}
    for item, row in zip(found, table.body):
        assert (item["claim"], item["env"], item["delta"], item["pair"]) == (row[2], row[0], row[1], row[3])
        said = next(w for w in words if row[4].startswith(w))
        assert item["here"] == words[said], (item, row)
        assert item["where"] == paper.CLAIM_SOURCES[item["claim"]]
    assert set(paper.CLAIM_SOURCES) == {c[0] for c in paper.ORDERING_CLAIMS}


def test_the_run_code_fingerprint_counts_code_not_prose():
    ppo = 'def train(cfg):\n    """Train."""\n    return cfg.lr * 2  # why\n'
    base = compare.run_code_fingerprint({"minirt/rl/ppo.py": ppo}, "torch==2.13.0\npandas==2.0\n")
    reworded = ppo.replace('"""Train."""', '"""Train PPO, as the paper does."""').replace("# why", "# because")
    assert compare.run_code_fingerprint({"minirt/rl/ppo.py": reworded}, "torch==2.13.0\npandas==3.0\n") == base
    changed = ppo.replace("* 2", "* 3")
    assert compare.run_code_fingerprint({"minirt/rl/ppo.py": changed}, "torch==2.13.0\n") != base
    assert compare.run_code_fingerprint({"minirt/rl/ppo.py": ppo}, "torch==2.14.0\n") != base  # a pinned package
    # the analysis modules and other files are not run code
    extra = {"minirt/rl/ppo.py": ppo, "minirt/results.py": "x = 1\n", "minirt/notes.txt": "words"}
    assert compare.run_code_fingerprint(extra, "torch==2.13.0") == base


def test_pairs_made_by_differing_code_are_no_verdict_unless_declared():
    a = dict(summary("CNN", 6.0, 0.1, 499712), minirt_commit="aaaaaaaaaaaa")
    b = dict(summary("CNN w/ skip", 8.0, 0.1, 499712), minirt_commit="bbbbbbbbbbbb cccccccccccc")
    rows = results.with_paper([a, b])
    same = {"aaaaaaaaaaaa": "111111111111", "bbbbbbbbbbbb": "111111111111", "cccccccccccc": "111111111111"}
    assert compare.ordering_verdicts(rows, fingerprints=same)[0]["verdict"] == "undecided"  # the paper's p = 0.051
    differs = dict(same, cccccccccccc="222222222222")
    refused = compare.ordering_verdicts(rows, fingerprints=differs)[0]
    assert refused["verdict"] == "code differs" and refused["code_versions"] == 2
    assert compare.family_verdicts([refused])[0]["p_here_holm"] is None  # out of the family
    declared = compare.ordering_verdicts(rows, fingerprints=differs, across_code=True)[0]
    assert declared["verdict"] == "undecided" and declared["code_versions"] == 2
    # unknown commits and uncommitted changes are versions of their own
    assert compare.code_versions([dict(a, minirt_commit="aaaaaaaaaaaa-dirty")], same) == {"unknown:aaaaaaaaaaaa-dirty"}
    assert len(compare.code_versions([a, b], {})) == 3


def test_the_stored_run_code_fingerprints_are_the_historys():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "-C", str(root), "rev-parse", "--git-dir"], capture_output=True).returncode:
        pytest.skip("not a git checkout: the history is not here to read")
    done = subprocess.run([sys.executable, str(root / "scripts" / "run_code.py"), "--check"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert results.load_run_code()  # the file is there and well formed


def test_a_damaged_run_code_file_is_refused(tmp_path):
    (tmp_path / "run_code.json").write_text('{"fingerprints": {"abc": "import os"}}')
    with pytest.raises(ValueError, match="12-hex-digit"):
        results.load_run_code(tmp_path)
    (tmp_path / "run_code.json").write_text("[1, 2")
    with pytest.raises(ValueError, match="not JSON"):
        results.load_run_code(tmp_path)
    (tmp_path / "run_code.json").write_text("[]")
    with pytest.raises(ValueError, match="must hold an object"):
        results.load_run_code(tmp_path)
    (tmp_path / "empty").mkdir()
    assert results.load_run_code(tmp_path / "empty") == {}  # no file: only runs of one commit are the same code


def test_learned_values_against_exact_ones_are_one_family():
    from scipy import stats as scipy_stats

    items = [dict(mean=0.70, se=0.01, n=5, exact=0.76, kind="skip", m="a"),
             dict(mean=0.70, se=0.01, n=5, exact=0.76, kind="skip", m="a"),    # the same measurement again
             dict(mean=0.75, se=0.01, n=5, exact=0.76, kind="vanilla", m="b")]
    out = compare.exact_verdicts(items)
    p_far = 2 * scipy_stats.t.sf(6.0, 4)    # (0.76 - 0.70) / 0.01 = 6 standard errors
    p_near = 2 * scipy_stats.t.sf(1.0, 4)
    assert [i["p"] for i in out] == pytest.approx([p_far, p_far, p_near])
    assert [i["p_holm"] for i in out] == pytest.approx([3 * p_far, 3 * p_far, min(1.0, max(3 * p_far, p_near))])
    assert [i["verdict"] for i in out] == ["below", "below", "undecided"]
    assert compare.verdict_tally(out, "kind", lambda i: i["m"]) == {"skip": {"below": (2, 1)},
                                                                    "vanilla": {"undecided": (1, 1)}}
    assert compare.verdict_tally(out, "kind")["skip"] == {"below": (2, 2)}


def test_rows_without_their_run_config_are_refused_by_name():
    rows = [dict(summary("CNN", 6.0, 0.1, 499712), variant="CNN")]
    with pytest.raises(ValueError, match="no run config for variant 'CNN' at delta '1'"):
        compare.normalised(rows, {})


def test_a_paired_pair_by_hand_and_as_one_of_a_family():
    a, b = {0: 1.0, 1: 2.0, 2: 3.0, 7: 9.0}, {0: 0.0, 1: 1.5, 2: 2.2}  # seed 7 has no partner
    item = compare.paired_pair(a, b, a="deep cut", b="skip cut", delta="1")
    assert item["seeds"] == [0, 1, 2] and item["test"] == "paired"
    assert (item["here"], item["p_here"]) == compare.paired_order([1.0, 2.0, 3.0], [0.0, 1.5, 2.2])
    assert item["means_here"] == pytest.approx((2.0, 3.7 / 3))
    assert item["paper"] is None and item["p_paper"] is None and item["verdict"] == "-"
    stated = compare.paired_pair(a, b, stated=-1)
    assert stated["verdict"] == "disagree" if stated["here"] == 1 else "undecided"
    # in a family of two, Holm doubles the smaller p; the stated order stays the paper's
    other = compare.pair((1.0, 0.5, 3), (1.0, 0.5, 3), a="x", b="y")
    out = compare.family_verdicts([stated, other])
    assert out[0]["p_here_holm"] == pytest.approx(min(1.0, 2 * stated["p_here"]))
    assert out[0]["paper"] == -1 and other["test"] == "welch"
    with pytest.raises(ValueError, match="share at least 2 seeds"):
        compare.paired_pair({0: 1.0, 1: 2.0}, {1: 1.0, 2: 2.0})
    with pytest.raises(ValueError, match="stated must be"):
        compare.paired_pair(a, b, stated=2)
    for bad in ({"here": 1}, {"seeds": [0]}, {"verdict": "agree"}):
        with pytest.raises(ValueError, match="labels must not take"):
            compare.paired_pair(a, b, **bad)
        with pytest.raises(ValueError, match="labels must not take"):
            compare.pair((1.0, 0.1, 3), (0.0, 0.1, 3), **bad)


def test_pairs_of_differing_code_stay_out_and_a_family_without_the_paper_shows_no_paper_column():
    ours = [compare.pair((1.0, 0.01, 5), (0.0, 0.01, 5), env="e", a="x", b="y", metric="m1"),
            compare.code_differs(compare.pair((0.9, 0.01, 5), (0.0, 0.01, 5), env="e", a="x", b="z", metric="m2"))]
    out = compare.family_verdicts(ours)
    assert out[0]["p_here_holm"] == pytest.approx(ours[0]["p_here"])  # a family of one
    assert out[1]["p_here_holm"] is None and out[1]["verdict"] == "code differs"
    table = compare.verdict_table(out, "c", extra=(("metric", "metric"),))
    assert table.header == ("a", "b", "metric", "here: a vs b", "verdict")
    assert table.body[1][-1] == "code differs"
    alone = compare.verdict_table(out[:1], "c")
    assert alone.header == ("a", "b", "here: a vs b")   # no paper, no verdict: neither column
    assert compare.paper_stats({"paper_mean": None}) is None
    assert compare.paper_stats({"paper_mean": 3.0, "paper_se": 0.5, "paper_n_seeds": 4}) == (3.0, 0.5, 4)


def test_input_ages_of_run_configs_and_their_text():
    from minirt import regret

    ppo_cfg = SimpleNamespace(net="auto", mlp_layers=3, delta="1/2", skip="proj-to-action", agent="pipelined")
    assert compare.input_ages(ppo_cfg) == regret.age_distribution(3, "1/2", "proj-to-action", "pipelined")
    assert compare.input_ages(ppo_cfg, deepest=True) == regret.age_distribution(3, "1/2", "none", "pipelined")
    sac_cfg = SimpleNamespace(num_layers=4, delta="4", skip="none", agent="pipelined")
    # four ticks of four env steps, at a random step of the tick the action is for
    assert compare.input_ages(sac_cfg) == {16: Fraction(1, 4), 17: Fraction(1, 4), 18: Fraction(1, 4),
                                           19: Fraction(1, 4)}
    with pytest.raises(ValueError, match="MLP actor"):
        compare.input_ages(SimpleNamespace(net="cnn", mlp_layers=3, delta="1", skip="none", agent="pipelined"))
    assert compare.age_text({3: 1}) == "3" and compare.age_text({2: 0.5, 3: 0.5}) == "2-3"
    with pytest.raises(ValueError, match="ages is empty"):
        compare.age_text({})
    assert compare.steps_text([{"steps": 100352}, {"steps": 59904}, {"steps": 59904}]) == "59,904/100,352"


def test_exact_rows_of_the_stored_toy_sweep_by_hand():
    from minirt import regret
    from minirt.envs import TOY_ENVS, toy_model

    rows = compare.exact_rows("depth_delay_toy")
    mdp = toy_model("minirt/StickyGuessing-v0")
    episode = TOY_ENVS["minirt/StickyGuessing-v0"]["episode_steps"]
    stored = {(r["variant"], r["delta"]): r for r in results.load_results("depth_delay_toy")}
    assert len(rows) == len(stored)
    for r in rows:
        row, cfg = r["row"], r["cfg"]
        assert r["mean"] == stored[row["variant"], row["delta"]]["eval_return_mean"] / episode
        ages = regret.age_distribution(cfg.mlp_layers, cfg.delta, cfg.skip, cfg.agent)
        assert r["exact"] == regret.random_delay_gain(mdp, ages)
        assert r["actor"] == ("instantaneous" if cfg.agent == "instantaneous" else compare.family(cfg))
        assert len(r["path_values"]) == cfg.mlp_layers + 1
        gaps = [abs(v - r["mean"]) for v in r["path_values"]]
        assert gaps[r["nearest_path"]] == min(gaps)
    assert [r["p_holm"] for r in rows] == pytest.approx(compare.holm([r["p"] for r in rows]))
    table = compare.exact_table(rows[:2], "c")
    assert table.header[:3] == ("actor", "N", "δ") and len(table.body) == 2
    with pytest.raises(ValueError, match="toy envs"):
        compare.exact_rows("depth_delay_cartpole")
    with pytest.raises(ValueError, match="items is empty"):
        compare.exact_table([], "c")


def item(actor, layers, delta, fresh, returns, mean, se=1.0, n=3):
    return dict(actor=actor, cfg=SimpleNamespace(mlp_layers=layers), fresh=fresh, mean=mean, se=se, n=n,
                row=dict(delta=delta, final_returns=returns, minirt_commit="aaaaaaaaaaaa"))


def test_pairs_of_equal_input_age_are_one_family_and_repeated_runs_no_evidence():
    items = [item("vanilla", 1, "1", {1: 1}, [1, 2, 3], 100.0),
             item("skip", 2, "1", {1: 1}, [4, 5, 6], 200.0),          # same age as the first: tested
             item("skip", 3, "1", {1: 1}, [4, 5, 6], 200.0),          # the second's computation again
             item("vanilla", 2, "1", {2: 1}, [7, 8, 9], 50.0)]        # alone in its age
    groups, tested, same = compare.equal_age_pairs(items)
    assert [len(g) for g in groups.values()] == [3, 1]
    assert [(a["cfg"].mlp_layers, b["cfg"].mlp_layers) for a, b in same] == [(2, 3)]
    assert [(v["a"], v["b"]) for v in tested] == [("vanilla N=1 δ=1", "skip N=2 δ=1"),
                                                  ("vanilla N=1 δ=1", "skip N=3 δ=1")]
    p = compare.welch(100.0, 1.0, 3, 200.0, 1.0, 3)
    assert [v["p_here_holm"] for v in tested] == pytest.approx([min(1.0, 2 * p)] * 2)
    assert all(v["here"] == -1 for v in tested) and tested[0]["rows"] == (items[0], items[1])
    # a run of other code: its pair is no verdict, unless declared
    items[1]["row"] = dict(items[1]["row"], minirt_commit="bbbbbbbbbbbb")
    _, tested, _ = compare.equal_age_pairs(items, fingerprints={})
    assert [v["verdict"] for v in tested] == ["code differs", "-"]
    assert tested[1]["p_here_holm"] == pytest.approx(p)   # a family of one
    _, declared, _ = compare.equal_age_pairs(items, across_code=True)
    assert [v["verdict"] for v in declared] == ["-", "-"] and declared[0]["p_here_holm"] is not None


def test_normalised_scores_of_stored_groups_count_each_groups_tables():
    items, rows = compare.normalised_scores([["mujoco_small", "mujoco_delta3_small", "hopper_delta4_small"]])
    assert {i["table"][0] for i in items} == {"mujoco_small"}
    configs = results.run_configs("mujoco_small", "mujoco_delta3_small", "hopper_delta4_small")
    assert all(compare.config_of(configs, r).num_layers == 3 for r in rows)   # the default depth only
    assert len({(i["env_id"], i["delta"]) for i in items}) == len({i["table"] for i in items})
    with pytest.raises(ValueError, match="at least one sweep"):
        compare.normalised_scores([[]])


def with_numbers(row, paper=None):
    """A summary row with the paper's columns set by hand: ``paper`` is (mean, se, seeds) or None."""
    mean, se, n = paper or (None, None, None)
    return dict(row, paper_mean=mean, paper_se=se, paper_n_seeds=n)


def test_statements_are_tested_here_and_on_the_papers_numbers_as_one_family():
    rows = [with_numbers(summary("LSTM", 8.0, 0.1, 499712), (10.0, 0.1, 3)),
            with_numbers(summary("CNN", 6.0, 0.1, 499712), (5.0, 0.1, 3)),
            with_numbers(summary("CNN w/ skip", 6.1, 0.5, 499712)),       # not in the paper's table
            with_numbers(summary("Sequential", 9.0, 0.1, 2415129), (9.0, 0.1, 3))]
    statements = {"5.1, the LSTM helps": ("LSTM", "CNN"), "C, the skip helps": ("CNN w/ skip", "CNN", 1),
                  "budgets": ("Sequential", "CNN")}
    out = compare.statement_verdicts(rows, statements, names={"CNN": "vanilla"}, fingerprints={})
    by = {v["where"]: v for v in out}
    lstm = by["5.1, the LSTM helps"]
    assert (lstm["a"], lstm["b"], lstm["env"], lstm["delta"]) == ("LSTM", "vanilla", "MinAtar/Breakout-v0", "1")
    assert lstm["p_here"] == compare.welch(8.0, 0.1, 3, 6.0, 0.1, 3)
    assert lstm["p_paper"] == compare.welch(10.0, 0.1, 3, 5.0, 0.1, 3)
    assert (lstm["here"], lstm["paper"], lstm["verdict"]) == (1, 1, "agree")
    skip = by["C, the skip helps"]
    assert skip["p_paper"] is None and skip["paper"] == 1 and skip["here"] == 0   # the stated order stands
    assert by["budgets"]["verdict"] == "budgets differ" and by["budgets"]["p_here_holm"] is None
    # the family: the two statements with a verdict, ours corrected over two
    assert [lstm["p_here_holm"], skip["p_here_holm"]] == pytest.approx(compare.holm([lstm["p_here"], skip["p_here"]]))
    # rows at one commit are one version; a row at another commit is another, and its pairs are out unless declared
    assert compare.statement_verdicts(rows, statements, fingerprints={"aaaaaaaaaaaa": "1"})[0]["verdict"] == "agree"
    two_commits = [dict(rows[0], minirt_commit="bbbbbbbbbbbb")] + rows[1:]
    refused = compare.statement_verdicts(two_commits, statements, fingerprints={"aaaaaaaaaaaa": "1"})
    assert refused[0]["verdict"] == "code differs"
    declared = compare.statement_verdicts(two_commits, statements, across_code=True)
    assert declared[0]["verdict"] == "agree"
    with pytest.raises(ValueError, match="no variant 'LSTM w/ aug'"):
        compare.statement_verdicts(rows, {"x": ("LSTM w/ aug", "CNN")}, fingerprints={})
    for bad in ({}, [("x", "LSTM", "CNN")], {"x": ("LSTM",)}):
        with pytest.raises(ValueError, match="statements must be"):
            compare.statement_verdicts(rows, bad, fingerprints={})


def test_the_verdicts_of_every_sweep_counted_and_the_pairs_that_disagree():
    rows = [with_numbers(summary("CNN", 8.0, 0.1, 499712), (5.0, 0.1, 3)),
            with_numbers(summary("CNN w/ skip", 6.0, 0.1, 499712), (10.0, 0.1, 3)),   # reversed: disagree
            with_numbers(summary("Sequential", 9.0, 0.1, 2415129), (9.0, 0.1, 3))]
    stored = {"minatar_small": rows}
    verdicts = compare.sweep_verdicts(stored)
    assert {v["summary"] for v in verdicts} == {"minatar_small"} and len(verdicts) == 3
    table = compare.verdict_count_table(verdicts)
    assert table.header == ("summary", "pairs", "budgets differ", "code differs", "agree", "disagree",
                            "undecided", "decided alone")
    assert table.body == [("minatar_small", "3", "2", "0", "0", "1", "0", "3")]
    leaders = compare.leaders_table(stored)
    assert leaders.body == [("MinAtar/Breakout-v0", "1", "Sequential", "CNN w/ skip")]
    disagreeing = compare.disagreement_table(verdicts)
    assert [row[1:3] for row in disagreeing.body][0] == ("CNN", "CNN w/ skip")
    assert [row[-1] for row in disagreeing.body] == ["disagree", "budgets differ", "budgets differ"]
    assert compare.disagreement_table([v for v in verdicts if v["verdict"] == "undecided"]) is None


def test_the_training_benchmark_report_reads_the_stored_record():
    import json

    from minirt import bench

    record = json.loads((results.RESULTS_DIR / "bench_training_cpu.json").read_text())
    lines, (sizes, throughput) = bench.training_report(record, width=88)
    assert all(len(line) <= 88 for line in lines)
    assert lines[0].startswith(record["machine"]["cpu"]) and record["minirt_commit"][:7] in lines[1]
    assert [row[0] for row in sizes.body] == list(bench.ppo_sizes())
    assert sizes.body[0][2] == f"{paper.PUBLIC_CODE_PPO['actor_parameters']:,}"
    assert len(throughput.body) == len(record["results"])
    first = record["results"][0]
    assert throughput.body[0][4] == f"{first['pipelined_steps_per_s'] / first['instantaneous_steps_per_s']:.2f}"
