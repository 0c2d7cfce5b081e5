"""The three agent kinds behind one interface, and delta's arithmetic in one module (minirt.timing)."""

import re
from pathlib import Path

import pytest
import torch

import minirt
from minirt import timing
from minirt.rl.agent import AGENTS, InstantaneousAgent, PipelinedAgent, SequentialAgent, agent_kind

ROOT = Path(__file__).resolve().parents[1]


def test_each_kind_realises_delta_its_own_way():
    assert PipelinedAgent.timing("2", 3) == (2, 1) and PipelinedAgent.timing("1/3", 3) == (1, 3)
    assert InstantaneousAgent.timing("1/2", 3) == (1, 2)
    assert SequentialAgent.timing("2", 5) == (10, 5)  # N delta env steps per action, all layers in one tick
    with pytest.raises(ValueError, match="integer delta"):
        SequentialAgent.timing("1/2", 5)
    with pytest.raises(ValueError, match="agent must be one of"):
        agent_kind("fast")
    assert tuple(AGENTS) == ("pipelined", "instantaneous", "sequential")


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
