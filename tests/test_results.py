import math
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

from minirt import paper, plotting, results, runs, sweep  # noqa: E402


def row(variant, mean, se=0.01, env="MiniGrid-Empty-Random-5x5-v0", delta="1"):
    return dict(env_id=env, variant=variant, delta=delta, n_seeds=3, steps=1000, final_return_mean=mean,
                final_return_se=se, eval_return_mean=float("nan"), eval_return_se=float("nan"))


def test_paper_rows_use_the_names_of_the_sweep_files():
    names = set()
    for path in (Path(__file__).resolve().parents[1] / "configs").glob("*.yaml"):
        names |= {(r.env_id, r.variant) for r in sweep.expand(sweep.load_sweep(path))}
    rows = paper.paper_results()
    assert len(rows) >= 30
    for r in rows:
        assert r["source"].startswith("table:") and r["se"] >= 0 and r["scale"] and r["n_seeds"] in (3, 10)
        assert (r["env_id"], r["variant"]) in names, r
    assert paper.paper_result("MiniGrid-DoorKey-5x5-v0", "CNN w/ skip")["mean"] == 0.930
    assert paper.paper_result("Hopper-v4", "SAC", "2")["source"] == "table:mujoco-sticky"
    assert paper.paper_result("Hopper-v4", "three layers", "1")["n_seeds"] == 10       # table 8's caption
    assert paper.paper_result("Hopper-v4", "three layers w/ proj-from-obs & aug", "1")["n_seeds"] == 3
    assert paper.paper_result("Hopper-v4", "no such variant") is None
    assert paper.paper_result("MiniGrid-Empty-Random-5x5-v0", "LSTM")["mean"] == 0.922    # table 11
    assert paper.paper_result("MiniGrid-DoorKey-5x5-v0", "CNN w/ skip & lstm")["se"] == 0.0097
    assert paper.paper_result("MinAtar/SpaceInvaders-v0", "LSTM")["mean"] == 34.31             # table 10
    assert paper.paper_result("MinAtar/SpaceInvaders-v0", "CNN w/ skip & exact aug & lstm")["se"] == 1.41
    from minirt.skips import SKIPS
    assert set(paper.SKIP_ABLATION) == {"MuJoCo", "MinAtar", "MiniGrid"}                 # table 1
    assert all(set(v) <= set(SKIPS) - {"none"} for v in paper.SKIP_ABLATION.values())
    assert paper.SKIP_ABLATION["MiniGrid"]["proj-to-action-res"] == (0.96, 0.002)


def test_with_paper_and_the_ordering_test():
    rows = results.with_paper([row("PPO", 0.9), row("CNN", 0.7), row("CNN w/ skip", 0.6), row("mine", 0.99)])
    assert rows[0]["paper_mean"] == 0.963 and rows[0]["paper_n_seeds"] == 3 and rows[3]["paper_mean"] is None
    verdicts = {(v["a"], v["b"]): v for v in results.ordering_verdicts(rows)}
    assert len(verdicts) == 3  # PPO, CNN and CNN w/ skip have paper numbers
    # the paper has CNN w/ skip (0.924 ± 0.0025) above CNN (0.812 ± 0.0137); here it is 0.1 below, at SE 0.01
    v = verdicts[("CNN", "CNN w/ skip")]
    assert v["paper"] == -1 and v["here"] == 1 and v["verdict"] == "disagree" and v["metric"] == "final_return"
    assert verdicts[("PPO", "CNN")]["verdict"] == "agree"
    # Welch's test by hand: t = 0.1 / sqrt(2) / 0.01, df = 4 for two rows of 3 seeds and equal SEs
    from scipy import stats
    assert results.welch(0.7, 0.01, 3, 0.6, 0.01, 3) == pytest.approx(2 * stats.t.sf(0.1 / (0.01 * 2 ** 0.5), 4))
    assert results.order((0.7, 0.01, 3), (0.6, 0.01, 3)) == 1 and results.order((0.6, 0.01, 3), (0.7, 0.01, 3)) == -1
    assert results.order((0.70, 0.05, 3), (0.72, 0.05, 3)) == 0
    sign, p = results.tested_order((0.6, 0.01, 3), (0.7, 0.01, 3))
    assert sign == -1 and p == results.welch(0.6, 0.01, 3, 0.7, 0.01, 3) < results.ALPHA
    p_close = results.welch(0.70, 0.05, 3, 0.72, 0.05, 3)
    assert results.order_text((0.70, 0.05, 3), (0.72, 0.05, 3)) == f"undecided (p = {p_close:.2g})"
    assert results.order_text((0.7, 0.01, 3), (0.6, 0.01, 3)).startswith("above (p = ")
    assert results.tested_text(-1, 0.0123) == "below (p = 0.012)"
    assert results.tested_text(1, 0.5, {1: "ahead", -1: "behind", 0: "undecided"}) == "ahead (p = 0.5)"
    with pytest.raises(ValueError, match="words must name the orders 1, -1 and 0"):
        results.tested_text(1, 0.5, {1: "ahead", -1: "behind"})
    r = row("CNN", 0.7, se=0.02)
    assert results.stats(r) == (0.7, 0.02, 3) and math.isnan(results.stats(r, "eval_return")[0])
    with pytest.raises(ValueError, match="key must be 'final_return' or 'eval_return'"):
        results.stats(r, "return")
    assert [results.agreement(p, h) for p, h in [(1, 1), (-1, 1), (0, 1), (1, 0)]] == [
        "agree", "disagree", "undecided", "undecided"]
    close = results.with_paper([row("CNN", 0.70, se=0.05), row("CNN w/ skip", 0.72, se=0.05)])
    assert [v["verdict"] for v in results.ordering_verdicts(close)] == ["undecided"]  # too close to tell
    # "mine" (0.99) is highest here but has no paper number: the leader is PPO, as in the paper
    assert results.leaders(rows) == {("MiniGrid-Empty-Random-5x5-v0", "1"): ("PPO", "PPO")}
    swapped = results.with_paper([row("PPO", 0.5), row("CNN", 0.7), row("CNN", 0.1, env="Nowhere-v0")])
    assert results.leaders(swapped) == {("MiniGrid-Empty-Random-5x5-v0", "1"): ("CNN", "PPO")}
    table = results.comparison_table(rows)
    text, html = str(table), table._repr_html_()
    assert "0.963 ± 0.001" in text and "mine" in text and text.count("\n") == len(rows) + 2  # caption, header, rule
    assert "3 seeds per row, 1,000 agent steps per run" in text and "agent steps" not in table.header
    assert 'class="minirt-table"' in html and "0.963 ± 0.001" in html and html == table._repr_html_()
    assert table.numeric == {"minirt final-10% return", "minirt eval return", "paper"}
    assert "text-align: right" in html
    # numeric columns by name or by index; anything else is refused, naming the columns
    assert results.Table(("a", "b"), [("x", "1")], numeric=(1,)).numeric == {"b"}
    for bad in (2, "c", True):
        with pytest.raises(ValueError, match="numeric must name columns"):
            results.Table(("a", "b"), [("x", "1")], numeric=(bad,))
    mixed = results.comparison_table(results.with_paper([row("PPO", 0.9), dict(row("CNN", 0.7), steps=2000)]))
    assert "agent steps" in mixed.header and "2,000" in str(mixed)
    # MuJoCo tables are ranked by the evaluation of the mean action, as the paper's table 8
    assert results.metric("Hopper-v4") == "eval_return" and results.metric("MinAtar/Breakout-v0") == "final_return"
    with pytest.raises(ValueError, match="2 seeds"):
        results.welch(1, 0.1, 1, 0, 0.1, 3)


def test_difference_combines_the_standard_errors():
    a, b = row("CNN", 0.5, se=0.3), row("CNN w/ skip", 0.9, se=0.4)
    assert results.difference(a, b) == pytest.approx((0.4, 0.5))
    assert results.difference(b, a)[0] == pytest.approx(-0.4)


def test_seed_table_shows_every_seed_and_reads_back(tmp_path):
    a = dict(row("PPO", 0.5), seeds="0 1 2", final_returns=[0.0, 0.75, 0.75])
    b = dict(row("CNN", 0.25), seeds="0 2", final_returns=[0.5, 0.0])
    old = row("CNN w/ skip", 0.9)  # a summary from before per-seed returns: left out
    lines = str(results.seed_table([a, b, old], digits=2)).splitlines()[1:]  # after the caption
    assert lines[0].split("  ")[-3:] == ["seed 0", "seed 1", "seed 2"] and len(lines) == 4
    assert lines[2].split()[-3:] == ["0.00", "0.75", "0.75"]
    assert lines[3].split()[-3:] == ["0.50", "-", "0.00"]  # seed 1 was not run
    (tmp_path / "x.csv").write_text("env_id,variant,delta,n_seeds,seeds,steps,final_returns,final_return_mean,"
                                    "final_return_se,eval_return_mean,eval_return_se,minirt_commit\n"
                                    "E,PPO,1,2,0 1,100,0 27.5,13.75,13.75,nan,nan,abc\n"
                                    "E,CNN,1,0,,100,,nan,nan,nan,nan,abc\n")
    rows = results.load_results("x", results_dir=tmp_path)
    assert rows[0]["final_returns"] == [0.0, 27.5] and rows[1]["final_returns"] == ""
    assert "27.5" in str(results.seed_table(rows))


def test_read_eval_and_missing_results(tmp_path):
    (tmp_path / "eval.csv").write_text("agent_steps,episodes,return_mean,return_se,length_mean,unfinished\n"
                                       "100,4,1.5,0.5,10.0,1\n")
    (ev,) = runs.read_eval(tmp_path)
    # an eval.csv from before the policy column: its rows are the deterministic policy's
    assert ev == dict(agent_steps=100, episodes=4, return_mean=1.5, return_se=0.5, length_mean=10.0, unfinished=1,
                      policy="deterministic")
    (tmp_path / "eval.csv").write_text("agent_steps,policy,episodes,return_mean,return_se,length_mean,unfinished\n"
                                       "100,deterministic,4,1.5,0.5,10.0,1\n100,sampled,4,0.5,0.5,12.0,0\n")
    assert [r["policy"] for r in runs.read_eval(tmp_path)] == ["deterministic", "sampled"]
    assert runs.final_eval(tmp_path) == (1.5, 4, 10.0) and runs.final_eval(tmp_path, "sampled") == (0.5, 4, 12.0)
    with pytest.raises(ValueError, match="no stored results"):
        results.load_results("nothing_here", results_dir=tmp_path)


def test_slider_gallery_is_deterministic_and_checks_its_arguments():
    import matplotlib.pyplot as plt

    def draw(a, b):
        fig, ax = plt.subplots(figsize=(2, 1))
        ax.plot([0, 1], [a, b])
        return fig

    one = plotting.slider_gallery(draw, {"a": [0, 1], "b": [1, 2, 3]}, defaults={"b": 2}, dpi=30).data
    two = plotting.slider_gallery(draw, {"a": [0, 1], "b": [1, 2, 3]}, defaults={"b": 2}, dpi=30).data
    assert one == two and one.count("data:image/png;base64,") == 6 + 1  # six images, one shown first
    assert 'type="range"' in one and 'value="1"' in one                  # b starts at its default
    with pytest.raises(ValueError, match="defaults"):
        plotting.slider_gallery(draw, {"a": [0, 1]}, defaults={"a": 5})
    with pytest.raises(ValueError, match="at least one"):
        plotting.slider_gallery(draw, {"a": []})
    named = plotting.slider_gallery(draw, {"a": [0, 1], "b": [1]}, names={"a": "δ"}, dpi=30).data
    assert "δ = <b" in named and "a = <b" not in named
    with pytest.raises(ValueError, match="names no parameter"):
        plotting.slider_gallery(draw, {"a": [0, 1]}, names={"b": "N"})


def test_plot_curves_and_live_curves():
    curves = [dict(env_id="E", variant=v, delta="1", env_steps=s, n_seeds=3, return_mean=m, return_se=0.1)
              for v in ("PPO", "CNN") for s, m in ((10, 0.1), (20, 0.5))]
    ax = plotting.plot_curves(curves, "E", "1")
    assert len(ax.lines) == 2 and ax.get_xlabel() == "environment steps"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["PPO (3 seeds)", "CNN (3 seeds)"]  # no paper row
    assert [plotting._short_count(x) for x in (0, 950, 40_000, 2_500_000)] == ["0", "950", "40k", "2.5M"]
    marked = plotting.plot_curves([dict(r, env_id="MinAtar/Breakout-v0") for r in curves], "MinAtar/Breakout-v0")
    (paper_axis,) = [a for a in marked.figure.axes if a is not marked]
    assert len(marked.lines) == 2 and len(paper_axis.lines) == 2  # two curves; the paper's two results, right axis
    assert marked.get_legend().get_texts()[-1].get_text() == "paper's final result (right axis)"
    assert marked.get_ylim()[1] < 1 < paper_axis.get_ylim()[1]  # the paper's returns (about 14-17) flatten nothing
    gappy = curves + [dict(curves[0], variant="LSTM", env_steps=s, return_mean=m) for s, m in
                      ((10, 0.2), (20, math.nan), (30, 0.4))]
    line = plotting.plot_curves(gappy, "E", "1", variants=["LSTM"]).lines[0]
    assert list(line.get_xdata()) == [10, 30] and list(line.get_ydata()) == [0.2, 0.4]  # the empty span is bridged
    with pytest.raises(ValueError, match="no curves"):
        plotting.plot_curves(curves, "E", "2")
    live = plotting.LiveCurves(title="t")
    add = live.callback("run")
    for k in range(3):
        add({"agent_steps": k, "recent_return": float(k)})
    xs, ys = live.series["run"]
    assert xs == [0, 1, 2] and ys == [0.0, 1.0, 2.0] and not math.isnan(ys[-1])


ROOT = Path(__file__).resolve().parents[1]
ARCHIVED = sorted(p.stem for p in (ROOT / "configs").glob("*.yaml") if (ROOT / "results" / "runs" / p.stem).is_dir())


@pytest.mark.parametrize("name", ARCHIVED)
def test_stored_summaries_are_recomputed_from_the_archive(name, tmp_path, monkeypatch):
    """A summary with an archive must be exactly what aggregating the archived runs gives.

    Exact on every CPU kind, byte for byte: the summary is float64 arithmetic in numpy on the few
    numbers per seed that the archive's CSV files hold, in one fixed order, with no torch kernel
    involved (ATEN_CPU_CAPABILITY does not reach it). It has held on the Intel Xeon (AVX-512) and
    AMD EPYC (AVX-512) machines this project runs on; a CPU that summed otherwise would fail here."""
    import shutil

    shutil.copytree(ROOT / "results" / "runs" / name, tmp_path / "results" / "runs" / name)
    monkeypatch.chdir(ROOT)  # the command column names the sweep file by its relative path
    sweep.aggregate(f"configs/{name}.yaml", runs_dir=tmp_path / "no-runs", results_dir=tmp_path / "results")
    for suffix in ("", "_curves"):
        stored = (ROOT / "results" / f"{name}{suffix}.csv").read_text()
        assert (tmp_path / "results" / f"{name}{suffix}.csv").read_text() == stored
    for run_dir in (tmp_path / "results" / "runs" / name).iterdir():  # records only, every run finished
        assert sorted(f.name for f in run_dir.iterdir()) <= sorted(runs.RECORD_FILES)
        assert runs.is_finished(run_dir)


def test_every_summary_has_its_archive():
    """So that a clean checkout can recompute every stored summary."""
    summaries = {p.stem for p in (ROOT / "results").glob("*.csv") if not p.stem.endswith("_curves")}
    assert summaries and summaries == set(ARCHIVED), "a summary without results/runs/<name>/ (is it git-ignored?)"


@pytest.mark.parametrize("name", ["speedup_cpu", "bench_training_cpu"])
def test_stored_benchmarks_say_where_they_came_from(name):
    """Every stored benchmark names its command, a clean minirt commit, the machine and its wall time."""
    import json

    data = json.loads((ROOT / "results" / f"{name}.json").read_text())
    assert data["command"].split()[:3] == ["python", "-m", "minirt"]  # a command of the installed package
    assert len(data["minirt_commit"]) == 40 and not data["minirt_commit"].endswith("-dirty")
    assert data["wall_time_s"] > 0 and data["machine"]["cores"] >= 1 and "seed" in data
    assert data["results"]


def test_check_widget_moves_every_control_and_names_the_failures():
    import ipywidgets as widgets

    seen = []

    def draw(a=1, b=0.5, c="x", d=3):
        seen.append((a, b, c, d))
        if a == 3 and c == "y":
            raise ValueError("boom")

    w = widgets.interactive(draw, a=widgets.IntSlider(value=1, min=1, max=4),
                            b=widgets.FloatSlider(value=0.5, min=0, max=1, step=0.25),
                            c=widgets.Dropdown(options=[("first", "x"), ("second", "y")]), d=widgets.fixed(3))
    assert len(plotting.widget_positions(w)) == 4 * 5 * 2             # every position: 40 <= 200
    seen.clear()
    with pytest.raises(RuntimeError, match=r"5 of 40 widget positions fail.*'a': 3.*'c': 'y'.*boom"):
        plotting.check_widget(w)
    assert len(set(seen)) == 40 and {d for *_, d in seen} == {3}
    sample = plotting.widget_positions(w, max_positions=12)
    # a sample: every value of every control at least once, and every corner
    assert {p["a"] for p in sample} == {1, 2, 3, 4} and {p["b"] for p in sample} == {0, 0.25, 0.5, 0.75, 1.0}
    assert {"a": 4, "b": 1.0, "c": "y", "d": 3} in sample and len(sample) == len({tuple(p.values()) for p in sample})
    ok = widgets.interactive(lambda a=1: None, a=widgets.IntSlider(value=1, min=1, max=4))
    assert plotting.check_widget(ok) == "widget positions drawn without error: all 4"


def test_which_summaries_hold_runs_evaluated_on_shared_episodes():
    import subprocess

    root = Path(__file__).resolve().parents[1]
    before = subprocess.run(["git", "rev-parse", results.OWN_EVAL_EPISODES_SINCE + "~1"], capture_output=True,
                            text=True, cwd=root).stdout.strip()
    after = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=root).stdout.strip()
    if not before:
        pytest.skip("needs the repository's history (not a shallow clone)")
    row = lambda *commits: {"minirt_commit": " ".join(c[:12] for c in commits)}  # noqa: E731
    assert results.own_eval_episodes([row(after)]) == "all runs"
    assert results.own_eval_episodes([row(before)]) == "no run"
    assert results.own_eval_episodes([row(after), row(before, after)]) == "some runs"
    assert results.own_eval_episodes([row("f" * 12)]) == "unknown"


def test_versus_exact_by_hand():
    from minirt.results import versus_exact

    # t = (0.9 - 1) / 0.02 = -5 with 4 degrees of freedom: p = 0.00749 (two-sided), below
    p, verdict = versus_exact(0.9, 0.02, 5, 1.0)
    assert abs(p - 0.007490) < 1e-5 and verdict == "below"
    assert versus_exact(0.99, 0.02, 5, 1.0)[1] == "undecided"
    assert versus_exact(1.2, 0.02, 5, 1.0)[1] == "above"
    assert versus_exact(1.0, 0.0, 3, 1.0) == (1.0, "undecided")
    assert versus_exact(1.0, 0.0, 3, 1.0 - 1e-13) == (1.0, "undecided")  # rounding of the exact value
    assert versus_exact(1.0, 0.0, 3, 0.99)[1] == "above"
    with pytest.raises(ValueError, match="2 seeds"):
        versus_exact(1.0, 0.1, 1, 1.0)


def test_normalised_scores_by_hand():
    from types import SimpleNamespace as Cfg

    from minirt.results import average_by_family, family, normalised

    def cfg(**kw):
        base = dict(agent="pipelined", skip="none", last_actions=0, last_actions_input="observation", frames=1,
                    lstm=False)
        return Cfg(**{**base, **kw})

    configs = {("PPO", "1"): cfg(agent="instantaneous"), ("CNN", "1"): cfg(),
               ("CNN w/ skip", "1"): cfg(skip="proj-to-action-res"),
               ("CNN w/ skip & aug", "1"): cfg(skip="proj-to-action-res", frames=4),
               ("exact", "1"): cfg(last_actions=5, last_actions_input="actor"),
               ("LSTM w/ aug", "1"): cfg(lstm=True, frames=4)}
    assert [family(c) for c in configs.values()] == ["undelayed", "vanilla", "skip", "skip & aug", "vanilla & exact aug",
                                                    "vanilla & lstm & aug"]

    def row(env, variant, mean, se):
        return {"env_id": env, "variant": variant, "delta": "1", "final_return_mean": mean, "final_return_se": se}

    rows = [row("A-v0", "PPO", 2.0, 0.0), row("A-v0", "CNN", 1.0, 0.1), row("B-v0", "PPO", 4.0, 0.4),
            row("B-v0", "CNN", 2.0, 0.0), row("C-v0", "CNN", 9.0, 0.0)]  # C has no undelayed agent: left out
    items = normalised(rows, configs)
    assert [(i["env_id"], i["mean"]) for i in items] == [("A-v0", 0.5), ("B-v0", 0.5)]
    assert abs(items[0]["se"] - 0.05) < 1e-12 and abs(items[1]["se"] - 0.05) < 1e-12  # 0.5 * 0.1, 0.5 * 0.1
    avg = average_by_family(items)["vanilla"]
    assert avg["tables"] == avg["entries"] == 2 and avg["mean"] == 0.5
    assert abs(avg["se"] - math.sqrt(2) * 0.05 / 2) < 1e-12
    # two vanilla variants on one table: two entries of one table
    twice = average_by_family(items + [{**items[0], "variant": "CNN again", "mean": 0.8}])["vanilla"]
    assert (twice["entries"], twice["tables"]) == (3, 2) and abs(twice["mean"] - 0.6) < 1e-12
    # the same env and delta from a second sweep, named as its own table: a third table
    other = [{**i, "table": ("second sweep", i["env_id"], i["delta"])} for i in items[:1]]
    assert average_by_family(items + other)["vanilla"]["tables"] == 3
    # an agent that saw five times the env steps of the others (the sequential one) is no entry
    configs[("Sequential CNN", "1")] = cfg(agent="sequential")
    budgets = [dict(r, env_steps=1000) for r in rows[:2]] + [dict(row("A-v0", "Sequential CNN", 1.5, 0.1), env_steps=5000),
                                                             dict(row("A-v0", "CNN w/ skip", 1.8, 0.1), env_steps=1000)]
    assert [i["variant"] for i in normalised(budgets, configs)] == ["CNN", "CNN w/ skip"]


def test_rows_evaluated_on_shared_episodes_show_no_evaluation_return():
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "-C", str(root), "cat-file", "-e", "af47ef630adb^{commit}"], capture_output=True).returncode:
        pytest.skip("the history that dates the rows is not here")
    old = dict(row("CNN", 0.7), eval_return_mean=0.5, eval_return_se=0.001, minirt_commit="af47ef630adb")
    new = dict(row("PPO", 0.9), eval_return_mean=0.8, eval_return_se=0.02, minirt_commit="12526aa57e59")
    table = results.comparison_table(results.with_paper([old, new]))
    by_variant = {line[1]: line for line in table.body}
    assert by_variant["CNN"][4] == "shared episodes" and by_variant["PPO"][4] == "0.800 ± 0.020"
    assert "before commit 766c4bb" in table.caption
    assert "shared episodes" not in results.comparison_table(results.with_paper([new])).caption


def test_the_overview_of_stored_summaries_and_the_constant_policy_check():
    stored, missing, table = results.overview(["minigrid_small", "no_such_summary"])
    assert list(stored) == ["minigrid_small"] and missing == ["no_such_summary"]
    assert [row[0] for row in table.body] == ["minigrid_small"] and table.body[0][1] == "configs/minigrid_small.yaml"
    forward = results.constant_policy_matches("minigrid_small", action=2)
    runs = {key: total for key, (_, total) in forward.items()}
    assert set(runs.values()) == {3} and len(runs) == len(stored["minigrid_small"])
    # DoorKey's door is locked: stepping forward never reaches the goal and returns 0, as does every
    # greedy evaluation that returns 0 there
    for (env, variant, delta), (same, _) in forward.items():
        row = next(r for r in stored["minigrid_small"] if (r["env_id"], r["variant"], r["delta"]) == (env, variant, delta))
        if "DoorKey" in env and row["eval_return_mean"] == 0:
            assert same == 3
    with pytest.raises(ValueError, match="no sweep file"):
        results.constant_policy_matches("no_such_sweep", action=2)


def test_the_overview_refuses_a_damaged_summary_instead_of_calling_it_missing(tmp_path):
    (tmp_path / "broken.csv").write_text("env_id,variant\n\x00\n")
    with pytest.raises(ValueError, match="broken.csv"):
        results.overview(["broken"], results_dir=tmp_path)
    assert results.overview(["absent"], results_dir=tmp_path)[1] == ["absent"]
