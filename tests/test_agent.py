"""The three agent kinds behind one interface, and delta's arithmetic in one module (minirt.timing)."""

import dataclasses
import math
import re
from fractions import Fraction
from pathlib import Path

import pytest
import torch

import minirt
from minirt import timing
from minirt.rl.agent import AGENTS, InstantaneousAgent, PipelinedAgent, SequentialAgent, agent_class

ROOT = Path(__file__).resolve().parents[1]


def test_each_agent_realises_delta_its_own_way():
    pipelined, fast = PipelinedAgent.timing("2", 3), PipelinedAgent.timing("1/3", 3)
    assert (pipelined.env_repeats, pipelined.layers_per_tick) == (2, 1)
    assert (fast.env_repeats, fast.layers_per_tick, fast.stages) == (1, 3, 1)
    assert InstantaneousAgent.timing("1/2", 3) == timing.Timing(Fraction(1, 2), 3, 2)
    sequential = SequentialAgent.timing("2", 5)  # N delta env steps per action, all layers in one tick
    assert (sequential.env_repeats, sequential.layers_per_tick, sequential.stages) == (10, 5, 1)
    with pytest.raises(ValueError, match="integer delta"):
        SequentialAgent.timing("1/2", 5)
    with pytest.raises(ValueError, match="agent must be one of"):
        agent_class("fast")
    assert tuple(AGENTS) == ("pipelined", "instantaneous", "sequential")
    assert all(cls.name == name for name, cls in AGENTS.items())


def test_the_older_name_of_agent_class_still_answers_with_a_warning():
    import minirt.rl.agent as module

    with pytest.warns(DeprecationWarning, match="agent_class"):
        assert module.agent_kind is agent_class


def test_the_lengths_the_algorithms_take_from_the_pipeline():
    net = minirt.PipelinedMLP(4, 2, hidden=8, num_layers=5, layers_per_tick=2)
    assert net.num_stages == timing.num_stages(5, 2) == 3
    pipelined, instantaneous = PipelinedAgent(net), InstantaneousAgent(net)
    assert (pipelined.burn_in(-1), pipelined.burn_in(4), pipelined.replay_length(2)) == (2, 4, 6)
    assert (instantaneous.burn_in(-1), instantaneous.burn_in(4), instantaneous.replay_length(2)) == (0, 0, 1)


def test_the_instantaneous_agent_runs_the_whole_net_on_the_current_observation():
    torch.manual_seed(0)
    net = minirt.PipelinedMLP(4, 2, hidden=8, num_layers=3)
    obs = torch.randn(5, 7, 4)
    state = net.initial_state(7)
    out, end = InstantaneousAgent(net).unroll(obs, state, torch.zeros(5, 7, dtype=torch.bool))
    assert torch.equal(out, net.instantaneous(obs.flatten(0, 1)).unflatten(0, (5, 7))) and end is state
    delayed, _ = PipelinedAgent(net).unroll(obs, state, torch.zeros(5, 7, dtype=torch.bool))
    assert torch.allclose(delayed, net.unroll(obs, state)[0])


def test_the_training_loops_hold_no_branch_on_the_agent_kind():
    for name in ("ppo.py", "sac.py"):
        text = (ROOT / "minirt" / "rl" / name).read_text()
        assert not re.search(r"agent\s*[!=]=", text), name


def test_delta_is_parsed_in_one_module():
    """Only minirt.timing builds a Fraction from delta or writes floor(k/delta)."""
    for path in (ROOT / "minirt").rglob("*.py"):
        if path.name == "timing.py":
            continue
        text = path.read_text()
        assert "def as_fraction" not in text and "limit_denominator" not in text, path
        assert not re.search(r"floor\(\s*Fraction\(", text), path


def test_one_timing_value_holds_what_follows_from_delta():
    t = timing.Timing.pipelined("2", 3)
    assert (t.delta, t.tick_steps, t.env_repeats, t.stages, t.stage_of) == (2, 2, 2, 3, (0, 1, 2, 3))
    assert t.tick_lengths == timing.RandomDelta({2: 1}) and not t.random
    assert [t.allowed_layers(k) for k in range(7)] == [0, 0, 1, 1, 2, 2, 3]
    half = timing.Timing.pipelined(0.5, 3)  # two layers share a one-step tick
    assert (half.layers_per_tick, half.env_repeats, half.stages, half.stage_of) == (2, 1, 2, (0, 1, 1, 2))
    random = timing.Timing.pipelined("1:0.9,2:0.1", 3)
    assert random.random and random.env_repeats == random.tick_lengths == timing.RandomDelta({1: 0.9, 2: 0.1})
    with pytest.raises(ValueError, match="distribution"):
        random.tick_steps
    with pytest.raises(ValueError, match="no env can repeat"):
        timing.Timing("3/2", 3).env_repeats  # the DAG keeps exact time at 3/2; no run can
    with pytest.raises(ValueError, match="delta"):
        timing.Timing.pipelined("3/2", 3)
    with pytest.raises(ValueError, match="one layer per tick"):
        timing.Timing({1: 0.5, 2: 0.5}, 3, layers_per_tick=2)
    for bad in (0, True, 1.5):
        with pytest.raises(ValueError, match="num_layers"):
            timing.Timing(1, bad)
    with pytest.raises(ValueError, match="more than the 1000"):
        timing.Timing.sequential(10**4, 3).env_repeats
    import numpy as np

    assert timing.Timing(np.int64(2), np.int64(3)).num_layers == 3 and type(t.num_layers) is int
    for call, arg, word in ((t.allowed_layers, -1, "lag"), (t.allowed_layers, 2.5, "lag"), (t.observation_time, 1.5, "tick"),
                            (t.action_step, None, "tick"), (t.action_step, True, "tick")):
        with pytest.raises(ValueError, match=word):
            call(arg)
    for layer in (0, 4, -1):
        with pytest.raises(ValueError, match="layer must be an integer in 1..3"):
            t.finish_time(layer, 1)
    assert t.allowed_layers(Fraction(5, 2)) == 1 and t.action_step(-1) == 0  # ages, and ticks before the first
    for bad in (10**100, 10**5):
        with pytest.raises(ValueError, match="num_layers must be an integer in 1..10,000"):
            timing.Timing(1, bad)
    for build in (lambda: timing.Timing.pipelined(1001, 3), lambda: timing.Timing.sequential(334, 3)):
        with pytest.raises(ValueError, match="more than the 1000"):
            build()  # refused when built, not later when an env asks
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.delta = 3
    assert t == timing.Timing(Fraction(2), 3) and hash(t) == hash(timing.Timing("2", 3))


@pytest.mark.parametrize("delta,num_layers,layers_per_tick", [(1, 3, 1), (2, 3, 1), ("3/2", 3, 1), ("1/2", 5, 2),
                                                              ("1/3", 4, 3), (2, 4, 4), ("2/5", 5, 1)])
def test_the_timing_is_the_dags(delta, num_layers, layers_per_tick):
    """The DAG, the audit and the nets read one timing: its ticks, observations and actions."""
    dag = minirt.PipelineDAG(num_layers, delta=delta, layers_per_tick=layers_per_tick)
    t = timing.Timing(delta, num_layers, layers_per_tick)
    assert dag.timing == t and dag.stage_of == t.stage_of and dag.tick_duration == t.tick_steps
    for tick in range(6):
        assert dag.observation_time(tick) == t.observation_time(tick)
        assert dag.action_step(tick) == t.action_step(tick) == math.ceil(t.finish_time(num_layers, tick))
    net = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=num_layers, layers_per_tick=layers_per_tick)
    assert net.stage_of == t.stage_of and net.num_stages == t.stages


def test_a_net_takes_the_timing_it_runs_at():
    t = timing.Timing.pipelined("1/2", 4)
    net = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=4, timing=t)
    assert net.timing is t and net.layers_per_tick == 2 and net.num_stages == 2
    cnn = minirt.PipelinedCNN((5, 5, 2), 3, channels=(4, 4), strides=(1, 1), hidden=8, timing=timing.Timing.pipelined(2, 4))
    assert cnn.num_layers == minirt.PipelinedCNN.depth((4, 4)) == 4 and cnn.timing.delta == 2
    assert minirt.PipelinedMLP(3, 2, num_layers=3).timing == timing.Timing(1, 3)  # the default
    with pytest.raises(ValueError, match="timing is for 4 layers; this net has 3"):
        minirt.PipelinedMLP(3, 2, num_layers=3, timing=t)
    for m in (1, 2, 3):  # even one equal to the default, or to the timing's: one way to say it
        with pytest.raises(ValueError, match="layers_per_tick or timing, not both"):
            minirt.PipelinedMLP(3, 2, num_layers=4, timing=t, layers_per_tick=m)
    with pytest.raises(AttributeError):
        net.timing = timing.Timing(1, 7)  # read-only: its stages are the net's
    import copy
    import pickle

    assert pickle.loads(pickle.dumps(net)).timing == copy.deepcopy(net).timing == t
    for bad in (3, None, "abc", (), (-1,)):
        with pytest.raises(ValueError, match="channels"):
            minirt.PipelinedCNN.depth(bad)
    with pytest.raises(ValueError, match="timing must be"):
        minirt.PipelinedMLP(3, 2, num_layers=4, timing="1/2")


def test_random_tick_lengths_are_immutable_so_a_timing_holding_them_stays_frozen():
    import pickle

    ticks = timing.RandomDelta({1: 0.5, 2: 0.5})
    t = timing.Timing(ticks, 3)
    seen = {t}
    with pytest.raises(TypeError):
        ticks.probs[1] = 0.25
    with pytest.raises(AttributeError, match="immutable"):
        ticks.probs = {7: 1}
    assert t in seen and pickle.loads(pickle.dumps(t)) == t
    with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
        ticks.sample(0, 5)
    import numpy as np

    assert timing.RandomDelta({np.int64(2): 1}) == timing.RandomDelta({2: 1})


def test_a_float_delta_is_read_once_when_a_timing_is_built():
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = timing.Timing.pipelined(1 / 3, 3)  # only rounding keeps 1/3 from a short decimal: one warning
    assert t.layers_per_tick == 3 and len(caught) == 1


def test_the_dag_and_the_audit_read_a_nets_delta_alike():
    from minirt.dag import net_delta

    net = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=3, timing=timing.Timing.pipelined(2, 3))
    assert net_delta(net) == minirt.PipelineDAG.from_net(net).delta == minirt.audit(net).delta == 2
    assert net_delta(minirt.PipelinedMLP(3, 2, hidden=4, num_layers=4, layers_per_tick=2)) == Fraction(1, 2)
    random = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=3, timing=timing.Timing.pipelined({1: 0.5, 2: 0.5}, 3))
    with pytest.raises(ValueError, match="random tick lengths.*pass delta="):
        minirt.PipelineDAG.from_net(random)
