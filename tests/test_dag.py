import math
from fractions import Fraction

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

import minirt  # noqa: E402
from minirt import DelayConstraintError, PipelineDAG  # noqa: E402

DELTAS = [0.4, 0.5, 1, 1.5, 2, 4]


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize("skip", minirt.SKIPS)
@pytest.mark.parametrize("delta", DELTAS)
def test_check_passes_and_delays_match_the_paper(n, skip, delta):
    dag = PipelineDAG(n, skip=skip, delta=delta)
    assert dag.check()
    d = Fraction(str(delta))
    # every lag obeys the constraint explicitly, and no action ever sees s_t
    for k, depths in dag.path_depths().items():
        assert k >= 1 and max(depths) <= math.floor(k / d)
    # in steady state the deepest path sees s_{t - ceil(N delta)} at best (paper section 3.1);
    # with a fractional delta observations arrive at integer times, so some steps lag one more
    steps = [r.step for r in dag.timeline()[dag.horizon // 2:] if r.actor == "agent"]
    longest = {dag.longest_path_delay(t) for t in steps}
    assert min(longest) == math.ceil(n * d) and max(longest) <= math.ceil(n * d) + 1
    if d.denominator == 1:
        assert longest == {n * d}
    shortest = {dag.shortest_path_delay(t) for t in steps}
    if skip != "none" and n > 1:
        assert min(shortest) == math.ceil(d)
    else:
        assert shortest == longest
    assert dag.actions_per_step == min(1, 1 / d)


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize("delta", DELTAS)
def test_sequential_mode(n, delta):
    d = Fraction(str(delta))
    dag = PipelineDAG(n, delta=delta, mode="sequential", skip="proj-to-action")
    assert dag.check()
    assert dag.actions_per_step == min(1, 1 / (n * d))
    assert dag.shortest_path_delay() >= math.ceil(n * d)  # every path starts from the same old obs


def test_skip_paths_for_three_layers():
    assert PipelineDAG(3).paths() == {3: {3: 1}}
    assert PipelineDAG(3, skip="proj-from-obs").paths() == {1: {1: 1}, 2: {2: 1}, 3: {3: 1}}
    assert PipelineDAG(3, skip="proj-to-action").paths() == {1: {1: 1}, 2: {2: 1}, 3: {3: 1}}
    assert PipelineDAG(3, skip="proj-to-action-res").paths() == {1: {1: 1}, 2: {2: 1}, 3: {2: 1, 3: 1}}
    assert PipelineDAG(3, skip="all").paths() == {1: {1: 1}, 2: {2: 2}, 3: {3: 1}}


def test_timeline_for_delta_three_halves():
    dag = PipelineDAG(3, delta=1.5)
    actors = [row.actor for row in dag.timeline(12)]
    # outputs finish at 1.5, 3, 4.5, 6, ... : the default policy fills every third step
    assert actors[3:12] == ["default", "agent", "agent"] * 3
    assert dag.actions_per_step == Fraction(2, 3)
    assert all(row.lags == (5,) for row in dag.timeline()[6:] if row.actor == "agent")


def test_timeline_for_integer_delta_two():
    dag = PipelineDAG(2, delta=2, skip="proj-to-action")
    rows = dag.timeline()
    assert [r.actor for r in rows[:6]] == ["default", "agent", "default", "agent", "default", "agent"]
    assert rows[-1].lags == (2, 4)


def test_macro_layers_run_within_a_tick():
    # delta = 1/2 with two layers per macro layer: the skip from layer 1 arrives a tick late
    grouped = PipelineDAG(3, skip="proj-to-action", delta=0.5, layers_per_tick=2)
    assert grouped.path_depths() == {1: (1,), 2: (2, 3)}
    assert grouped.check()
    # the same delta without grouping: layers tick twice per env step
    assert PipelineDAG(3, skip="proj-to-action", delta=0.5).path_depths() == {1: (1, 2), 2: (3,)}


def test_recurrent_stage_paths():
    dag = PipelineDAG(3, recurrent_layers=(2,), horizon=8)
    depths = dag.path_depths()
    assert depths[3] == (3,) and depths[5] == (3, 4, 5)
    assert dag.check()


@pytest.mark.parametrize("reads", ["same-tick", "both"])
def test_leaky_reads_are_rejected(reads):
    dag = PipelineDAG(3, reads=reads)
    assert dag.violations()
    with pytest.raises(DelayConstraintError, match="floor"):
        dag.check()


def test_draw_returns_axes_with_labels():
    fig, ax = plt.subplots()
    out = PipelineDAG(4, skip="proj-to-action-res", delta=1.5).draw(ax)
    assert out is ax and ax.get_xlabel() == "time (env steps)" and ax.get_ylabel() == "layer"
    assert len(ax.patches) > 0
    plt.close(fig)


@pytest.mark.parametrize("kwargs,word", [
    (dict(num_layers=0), "num_layers"),
    (dict(num_layers=3, skip="bad"), "skip"),
    (dict(num_layers=3, delta=0), "delta"),
    (dict(num_layers=3, delta=-1), "delta"),
    (dict(num_layers=3, delta="fast"), "delta"),
    (dict(num_layers=3, mode="serial"), "mode"),
    (dict(num_layers=3, reads="never"), "reads"),
    (dict(num_layers=3, residual_layers=(4,)), "residual_layers"),
    (dict(num_layers=3, mode="sequential", layers_per_tick=2), "layers_per_tick"),
])
def test_bad_arguments(kwargs, word):
    with pytest.raises(ValueError, match=word):
        PipelineDAG(**kwargs)


def test_bad_step():
    dag = PipelineDAG(3, delta=2)
    with pytest.raises(ValueError, match="default policy"):
        dag.paths(step=dag.horizon - 1 if dag.timeline()[-2].actor == "default" else dag.horizon)
    with pytest.raises(ValueError, match="horizon"):
        dag.paths(step=dag.horizon + 1)


def test_action_inputs_in_the_dag():
    # a vanilla 3-layer net whose layers all read the last 3 actions: a_(t-k) through at most k layers
    dag = PipelineDAG(3, action_layers=(1, 2, 3), num_last_actions=3)
    assert dag.action_path_depths() == {1: (1,), 2: (1, 2), 3: (1, 2, 3), 4: (2, 3), 5: (3,)}
    assert dag.path_depths() == {3: (3,)} and dag.check()
    assert PipelineDAG(3).action_path_depths() == {}
    # delta = 2 (one tick per two env steps): lags double, layers stay
    assert PipelineDAG(3, delta=2, action_layers=(3,), num_last_actions=2).action_path_depths() == {2: (1,), 4: (1,)}
    # one layer per tick at delta = 2/5: the previous tick's output may carry the same env step's stamp
    # (lag 0), but it exists a tick earlier, and an action's age counts from then: at step 19 the
    # output of tick 45 (done at 18.4) is 0.6 steps old, enough for one layer of 0.4
    fed_back = PipelineDAG(5, delta="2/5", action_layers=(4, 5), num_last_actions=1)
    assert fed_back.action_path_depths() == {0: (1,), 1: (2,)}
    assert fed_back.action_age(19, 45) == Fraction(3, 5) and fed_back.check()
    # what no age allows: a layer that reads, in the same tick, the layer below it that read the action
    leaky = PipelineDAG(5, delta="2/5", action_layers=(4, 5), num_last_actions=1, reads="same-tick")
    assert (1, 0, 2) in leaky.action_violations()
    with pytest.raises(minirt.DelayConstraintError):
        leaky.check()
    with pytest.raises(ValueError, match="go together"):
        PipelineDAG(3, action_layers=(3,))


def test_one_parser_for_delta_reads_floats_as_the_fraction_they_round():
    from minirt.timing import as_fraction, env_repeats, layers_per_tick

    with pytest.warns(UserWarning, match="read as 1/3"):
        assert as_fraction(1 / 3) == Fraction(1, 3)
    assert as_fraction(0.4) == Fraction(2, 5) and as_fraction(2.5) == Fraction(5, 2) and as_fraction("2/5") == Fraction(2, 5)
    for bad in (0.123456789, 1e-7, float("nan"), float("inf"), True, "x", -1):
        with pytest.raises(ValueError, match="delta"):
            as_fraction(bad)
    # the same delay everywhere: the DAG, the closed form, the env
    with pytest.warns(UserWarning):
        dag = PipelineDAG(5, delta=1 / 3)
    assert dag.delta == Fraction(1, 3)
    assert dag.observation_lags() == PipelineDAG(5, delta="1/3").observation_lags()
    with pytest.warns(UserWarning):
        assert minirt.regret.pipelined_delay(5, 1 / 3) == minirt.regret.pipelined_delay(5, "1/3")
    with pytest.warns(UserWarning):
        assert env_repeats(1 / 3) == 1
    with pytest.warns(UserWarning):
        assert layers_per_tick(1 / 3) == 3
