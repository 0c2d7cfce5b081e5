import itertools
from fractions import Fraction

import pytest
import torch
from torch import nn

import minirt
from minirt import DelayConstraintError, PipelineDAG, PipelinedCNN, PipelinedMLP
from minirt.timing import allowed_layers

SMALL_CNN = dict(channels=(3, 4, 4), hidden=8)


@pytest.mark.parametrize("skip,lstm,last_action_dim,m",
                         list(itertools.product(minirt.SKIPS, (False, True), (0, 2), (1, 2, 3))))
def test_audit_mlp_every_variant(skip, lstm, last_action_dim, m):
    net = PipelinedMLP(3, 2, hidden=6, num_layers=4, skip=skip, lstm=lstm,
                       last_action_dim=last_action_dim, layers_per_tick=m)
    report = minirt.audit(net)
    assert report.ok and report.dag_paths == report.paths
    assert 0 not in report.paths  # never sees s_t
    assert minirt.observation_lags(net) == PipelineDAG.from_net(net, horizon=11).observation_lags(10)


@pytest.mark.parametrize("skip,lstm,m", list(itertools.product(minirt.SKIPS, (False, True), (1, 2))))
def test_audit_cnn_every_variant(skip, lstm, m):
    net = PipelinedCNN((6, 6, 2), 3, skip=skip, lstm=lstm, last_action_dim=2, layers_per_tick=m,
                       **SMALL_CNN)
    report = minirt.audit(net, horizon=8)
    assert report.ok and report.dag_paths == report.paths


def test_audit_minigrid_cnn_full_size():
    net = PipelinedCNN((56, 56, 3), 7, strides=(4, 2, 1), skip="proj-to-action-res")
    report = minirt.audit(net, horizon=6)
    # pooled skips reach the action at lags 1..4 with depth = lag; the residual on conv 3
    # gives lag 5 a path through 4 layers next to the 5-layer main path
    assert report.paths == {1: (1,), 2: (2,), 3: (3,), 4: (3, 4), 5: (4, 5)}


def test_vanilla_paths_are_exactly_n_layers_n_ticks():
    net = PipelinedMLP(4, 2, hidden=5, num_layers=5)
    assert minirt.measure_paths(net) == {5: (5,)}


# --------------------------------------------------------------------------- leaky nets
class LeakyMLP(nn.Module):
    """Three layers where layers 2 and 3 read the layer below in the *same* tick
    (``reads="same-tick"``) or both the same and the previous tick (``"both"``, the wiring
    of the paper's public CNN code); ``peek=True`` lets layer 1 read the current obs."""

    num_layers, layers_per_tick, obs_dim, last_action_dim = 3, 1, 3, 0
    architecture = dict(num_layers=3, skip="none", layers_per_tick=1, residual_layers=(),
                        recurrent_layers=())

    def __init__(self, reads="same-tick", peek=False):
        super().__init__()
        self.reads, self.peek = reads, peek
        k = 2 if reads == "both" else 1
        self.l1, self.l2, self.l3 = nn.Linear(3, 4), nn.Linear(4 * k, 4), nn.Linear(4 * k, 2)
        self.act = nn.ReLU()

    def initial_state(self, batch_size):
        dt = self.l1.weight.dtype
        return {"obs": torch.zeros(batch_size, 3, dtype=dt), "h1": torch.zeros(batch_size, 4, dtype=dt),
                "h2": torch.zeros(batch_size, 4, dtype=dt)}

    def _input(self, fresh, latched):
        if self.reads == "same-tick":
            return fresh
        if self.reads == "both":
            return torch.cat([fresh, latched], dim=1)
        return latched

    def forward(self, obs, state):
        x = obs.to(self.l1.weight.dtype)
        h1 = self.act(self.l1(x if self.peek else state["obs"]))
        h2 = self.act(self.l2(self._input(h1, state["h1"])))
        out = self.l3(self._input(h2, state["h2"]))
        return out, {"obs": x, "h1": h1, "h2": h2}


@pytest.mark.parametrize("reads", ["same-tick", "both"])
def test_audit_catches_same_tick_reads(reads):
    net = LeakyMLP(reads)
    with pytest.raises(DelayConstraintError, match="breaks"):
        minirt.audit(net)
    report = minirt.audit(net, raise_on_failure=False)
    assert report.violations and not report.ok
    # the measured paths are exactly those of the DAG of the leaky design ...
    assert report.paths == PipelineDAG(3, reads=reads, horizon=9).path_depths(8)
    # ... and differ from the correct pipeline's, which the audit reports
    assert "disagree" in report.mismatch
    if reads == "both":  # same lags as the correct net: lags alone would not see the leak
        assert report.lags == [1, 2, 3]
        assert report.paths[1] == (3,)


def test_audit_catches_reading_the_current_observation():
    net = LeakyMLP("same-tick", peek=True)  # the whole net on s_t: an instantaneous agent
    report = minirt.audit(net, raise_on_failure=False)
    assert report.paths == {0: (3,)} and report.violations == [(0, 3)]
    assert minirt.observation_lags(net) == [0]
    # peeking at the first layer only: s_(t-2) through 3 layers, still too many
    report = minirt.audit(LeakyMLP("previous-tick", peek=True), raise_on_failure=False)
    assert report.paths == {2: (3,)} and report.violations == [(2, 3)]


class LeakyConvStack(PipelinedCNN):
    """A PipelinedCNN whose conv blocks also read the same tick's output of the block below,
    as the paper's public code does: the lags stay 1..N but s_{t-1} crosses several layers."""

    def __init__(self):
        super().__init__((6, 6, 2), 3, skip="proj-to-action-res", **SMALL_CNN)
        self.stage_of = (0, 1, 1, 1, 4, 5)  # conv 1-3 share a tick while declared one per tick


def test_audit_catches_the_paper_code_conv_leak():
    net = LeakyConvStack()
    report = minirt.audit(net, horizon=8, raise_on_failure=False)
    assert not report.ok
    assert report.paths[1] == (1,) and max(report.paths[2]) == 4  # s_(t-2) through 4 layers in 2 ticks
    assert (2, 4) in report.violations and "disagree" in report.mismatch
    # the correct net of the same shape passes
    assert minirt.audit(PipelinedCNN((6, 6, 2), 3, skip="proj-to-action-res", **SMALL_CNN), horizon=8).ok


def test_audit_refuses_modules_it_cannot_read():
    class Odd(nn.Module):
        def __init__(self):
            super().__init__()
            self.w = nn.Parameter(torch.ones(3))

    net = PipelinedMLP(3, 2, hidden=4, num_layers=2)
    net.extra = Odd()
    with pytest.raises(ValueError, match="cannot attribute"):
        minirt.audit(net)


def test_audit_needs_a_dag_for_undeclared_nets():
    net = LeakyMLP("previous-tick")
    del LeakyMLP.architecture
    try:
        with pytest.raises(ValueError, match="architecture"):
            minirt.audit(net)
        assert minirt.audit(net, dag=False).ok  # the constraint alone can still be checked
    finally:
        LeakyMLP.architecture = dict(num_layers=3, skip="none", layers_per_tick=1, residual_layers=(),
                                     recurrent_layers=())


def test_audit_refuses_a_layer_applied_twice_per_tick():
    class Twice(LeakyMLP):
        def forward(self, obs, state):
            x = obs.to(self.l1.weight.dtype)
            h = self.l1(x)
            for _ in range(10):  # the same layer ten times in one tick: deeper than any budget
                h = self.l2(h)
            return self.l3(h), {"obs": x, "h1": h, "h2": h}

    net = Twice("previous-tick")
    net.l2 = nn.Linear(4, 4)
    with pytest.raises(ValueError, match="at most once per tick"):
        minirt.measure_paths(net, horizon=2)


def test_audit_bad_horizon():
    with pytest.raises(ValueError, match="horizon"):
        minirt.measure_paths(PipelinedMLP(3, 2), horizon=0)


def test_report_summary_reads_well():
    text = minirt.audit(PipelinedMLP(3, 2, hidden=4, skip="proj-to-action")).summary()
    assert "s_(t-1): through 1 layer (allowed <= 1)" in text and text.endswith("audit passed")


# --------------------------------------------------------------------------- action inputs
@pytest.mark.parametrize("make", [
    lambda: PipelinedMLP(3, 4, hidden=6, num_layers=3, skip="proj-from-obs", last_action_dim=6, num_last_actions=3),
    lambda: PipelinedCNN((6, 6, 2), 3, skip="proj-to-action-res", last_action_dim=3, num_last_actions=1, **SMALL_CNN),
    lambda: PipelinedCNN((6, 6, 2), 3, last_action_dim=6, num_last_actions=2, **SMALL_CNN),
])
def test_the_actor_input_sees_each_of_its_last_k_actions_through_one_layer(make):
    net = make()
    report = minirt.audit(net, horizon=8)
    k = net.num_last_actions
    assert report.ok and report.dag_action_paths == report.action_paths
    for lag in range(1, k + 1):  # a_(t-1) ... a_(t-K) reach a_t through the output layer alone
        assert report.action_paths[lag][0] == 1
    assert min(report.action_paths) == 1 and 0 not in report.action_paths  # never a_t itself
    assert "a_(t-1): through 1 layer (" in report.summary()


def test_nets_without_action_input_have_no_action_paths():
    net = PipelinedMLP(3, 2, hidden=4)
    assert minirt.measure_paths(net, inputs="action") == {}
    assert minirt.audit(net).action_paths == {}
    with pytest.raises(ValueError, match="inputs"):
        minirt.measure_paths(net, inputs="reward")


class ActionPeekMLP(LeakyMLP):
    """A correct three-layer pipeline on the observations, but the last action enters layer 1 and
    flows through layers 2 and 3 in the same tick: a_(t-1) through 3 layers in one tick."""

    last_action_dim, num_last_actions = 2, 1
    architecture = dict(num_layers=3, skip="none", layers_per_tick=1, residual_layers=(),
                        recurrent_layers=(), action_layers=(1, 2, 3), num_last_actions=1)

    def __init__(self):
        super().__init__("previous-tick")
        self.la = nn.Linear(2, 4)
        self.l2b, self.l3b = nn.Linear(4, 4), nn.Linear(4, 2)

    def forward(self, obs, state, last_action):
        out, new_state = super().forward(obs, state)
        return out + self.l3b(self.l2b(self.la(last_action.to(out.dtype)))), new_state


def test_audit_catches_an_action_read_through_too_many_layers():
    report = minirt.audit(ActionPeekMLP(), raise_on_failure=False)
    assert report.paths == {3: (3,)} and not report.violations  # the observations are fine
    assert report.action_paths == {1: (3,)} and report.action_violations == [(1, 3)]
    assert not report.ok and "disagree" in report.mismatch
    with pytest.raises(DelayConstraintError, match="a_\\(t-1\\): through 3 layers"):
        minirt.audit(ActionPeekMLP())


@pytest.mark.parametrize("skip", minirt.SKIPS)
@pytest.mark.parametrize("delta", [2, 3])
def test_audit_at_an_integer_delta_counts_lags_in_env_steps(skip, delta):
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, skip=skip, last_action_dim=4, num_last_actions=2)
    at_one = minirt.audit(net)
    report = minirt.audit(net, delta=delta)
    assert report.ok and report.delta == delta
    assert report.paths == {k * delta: d for k, d in at_one.paths.items()}
    assert report.action_paths == {k * delta: d for k, d in at_one.action_paths.items()}
    # the DAG's own delta is the default, and agrees
    assert minirt.audit(net, dag=PipelineDAG.from_net(net, delta=delta)).paths == report.paths


def test_audit_refuses_what_it_cannot_audit():
    net = PipelinedMLP(3, 2, hidden=6, num_layers=4, layers_per_tick=2)
    assert minirt.audit(net, delta="1/2").ok
    with pytest.raises(ValueError, match="layers_per_tick=4"):
        minirt.audit(net, delta="1/4")
    with pytest.raises(ValueError, match="delta must be >= 1 or 1/m"):
        minirt.audit(net, delta="2/5")
    with pytest.raises(ValueError, match="differs from the delta of dag"):
        minirt.audit(PipelinedMLP(3, 2, num_layers=3), delta=2, dag=PipelineDAG(3, delta=3))
    with pytest.raises(ValueError, match="minirt interface.*Linear lacks initial_state"):
        minirt.audit(nn.Linear(4, 2))


def test_a_wrong_observation_shape_is_named_as_given():
    net = PipelinedMLP(4, 2, num_layers=3)
    with pytest.raises(ValueError, match=r"\(B, obs_dim\).*got \(4,\)"):
        net(torch.zeros(4), net.initial_state(1))
    cnn = PipelinedCNN((5, 5, 3), 2, **SMALL_CNN)
    with pytest.raises(ValueError, match=r"\(B, H, W, C\).*got \(5, 5, 3\)"):
        cnn(torch.zeros(5, 5, 3), cnn.initial_state(1))


def test_audit_summary_says_layer_for_one():
    text = minirt.audit(PipelinedMLP(3, 2, num_layers=2, skip="proj-from-obs")).summary()
    assert "through 1 layer (" in text and "1 layers" not in text


@pytest.mark.parametrize("skip", minirt.SKIPS)
@pytest.mark.parametrize("kind", ["mlp", "mlp-lstm", "cnn"])
def test_audit_at_a_fractional_delta_follows_the_dag_timing(skip, kind):
    # δ = 3/2: a tick lasts 1.5 env steps, so the lags in env steps differ from tick to tick
    if kind == "cnn":
        net = PipelinedCNN((6, 6, 2), 3, skip=skip, **SMALL_CNN)
    else:
        net = PipelinedMLP(3, 2, hidden=6, num_layers=3, skip=skip, lstm=kind == "mlp-lstm")
    report = minirt.audit(net, delta="3/2", horizon=8)
    assert report.ok and report.paths == report.dag_paths and 0 not in report.paths


@pytest.mark.parametrize("skip", minirt.SKIPS)
def test_action_inputs_at_a_fractional_delta_pass_by_their_age(skip):
    # δ = 3/2: the output of a tick exists half a step before the step it is applied in, and the next
    # tick's first layer starts on it then: a_(t-1) through one layer is 1.5 steps old, floor(1.5/δ) = 1
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, skip=skip, last_action_dim=2, num_last_actions=2)
    report = minirt.audit(net, delta="3/2", horizon=8)
    assert report.ok and report.action_paths == report.dag_action_paths and 1 in report.action_paths
    dag = PipelineDAG.from_net(net, delta="3/2")
    assert dag.check() and report.action_limits[1] == 1 > allowed_layers(1, Fraction(3, 2))
    # where ticks end on a step, the age is the lag: floor(k/δ) as for an observation
    for delta in (Fraction(1), Fraction(2), Fraction(3)):
        report = minirt.audit(net, delta=delta)
        assert report.action_limits == {k: allowed_layers(k, delta) for k in report.action_paths}


def test_an_action_through_more_layers_than_its_age_allows_fails():
    # a leaky DAG (a layer reads the one below in the same tick) carries a_(t-1) through three layers
    # in one tick at δ = 3/2: refused, with the age it used
    assert PipelineDAG(3, delta="3/2", action_layers=(1,), num_last_actions=1).check()
    bad = PipelineDAG(3, delta="3/2", action_layers=(1,), num_last_actions=1, reads="same-tick")
    assert bad.action_violations()[0] == (3, 1, 3)       # step 3: a_(t-1), 1.5 steps old, 3 layers
    assert bad.action_age(3, 0) == Fraction(3, 2)        # tick 0 ends at 1.5, its action applied at step 2
    with pytest.raises(DelayConstraintError, match=r"floor\(2/\(3/2\)\)"):
        bad.check()


# --------------------------------------------------------------------------- nets that hide a dependence
class HonestMLP(nn.Module):
    """One layer on the previous tick's observation: out_t = l1(s_(t-1)). Subclasses add a leak."""

    num_layers, layers_per_tick, obs_dim, last_action_dim = 1, 1, 3, 0
    architecture = dict(num_layers=1, skip="none", layers_per_tick=1, residual_layers=(), recurrent_layers=())

    def __init__(self):
        super().__init__()
        self.l1 = nn.Linear(3, 2)

    def initial_state(self, batch_size):
        return {"obs": torch.zeros(batch_size, 3, dtype=self.l1.weight.dtype)}

    def honest(self, obs, state):
        x = obs.to(self.l1.weight.dtype)
        return self.l1(state["obs"]), {"obs": x}, x

    def forward(self, obs, state):
        out, state, _ = self.honest(obs, state)
        return out, state


class FunctionalReluLeak(HonestMLP):
    """Adds relu(l2(s_t)) with negative weights and a positive bias: the linearised copy (biases zeroed,
    positive inputs) sees nothing, the real module moves."""

    def __init__(self):
        super().__init__()
        self.l2 = nn.Linear(3, 2)
        with torch.no_grad():
            self.l2.weight.copy_(-self.l2.weight.abs())
            self.l2.bias.fill_(1.0)

    def forward(self, obs, state):
        out, state, x = self.honest(obs, state)
        return out + torch.relu(self.l2(x)), state


class RootParameterLeak(HonestMLP):
    """F.linear on s_t with a parameter of the net itself."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.randn(2, 3))

    def forward(self, obs, state):
        out, state, x = self.honest(obs, state)
        return out + torch.nn.functional.linear(x, self.w), state


class BufferWeightLeak(HonestMLP):
    """The same with the weight held as a buffer, which holds no parameter to refuse."""

    def __init__(self):
        super().__init__()
        self.register_buffer("w", torch.randn(2, 3))

    def forward(self, obs, state):
        out, state, x = self.honest(obs, state)
        return out + x @ self.w.T, state


class TrainingOnlyLeak(HonestMLP):
    """Reads s_t only in train mode (the old audit ran an eval copy)."""

    def __init__(self):
        super().__init__()
        self.l2 = nn.Linear(3, 2)

    def forward(self, obs, state):
        out, state, x = self.honest(obs, state)
        return (out + self.l2(x) if self.training else out), state


class FunctionalConvLeak(nn.Module):
    """A one-layer conv pipeline that adds F.conv2d of the current frame with its own conv's weight."""

    num_layers, layers_per_tick, obs_shape, last_action_dim = 1, 1, (4, 4, 1), 0
    architecture = dict(num_layers=1, skip="none", layers_per_tick=1, residual_layers=(), recurrent_layers=())

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(1, 2, 3)

    def initial_state(self, batch_size):
        return {"obs": torch.zeros(batch_size, 1, 4, 4, dtype=self.conv.weight.dtype)}

    def forward(self, obs, state):
        x = obs.to(self.conv.weight.dtype).movedim(-1, -3)
        out = self.conv(state["obs"]) + torch.nn.functional.conv2d(x, self.conv.weight)
        return out.flatten(1), {"obs": x}


class InPlaceBufferLeak(HonestMLP):
    """Writes s_t into a buffer in place (outside autograd) before reading it back, through no weight layer."""

    def __init__(self):
        super().__init__()
        self.register_buffer("seen", torch.zeros(0))

    def forward(self, obs, state):
        out, state, x = self.honest(obs, state)
        with torch.no_grad():
            self.seen.resize_(x.shape).copy_(x)
        return out + torch.tanh(self.seen[:, :2]), state


class StepFunctionLeak(HonestMLP):
    """A step function of s_t: no gradient, and nothing for positive inputs (the linear reading's)."""

    def forward(self, obs, state):
        out, state, x = self.honest(obs, state)
        return out + (x[:, :2] < 0).to(out.dtype), state


class EpisodeStartLeak(HonestMLP):
    """Reads s_t only at the first tick of an episode, as the agents mark it with ``reset``."""

    def __init__(self):
        super().__init__()
        self.l2 = nn.Linear(3, 2)

    def forward(self, obs, state, reset=None):
        out, state, x = self.honest(obs, state)
        if reset is not None and bool(reset.any()):
            out = out + self.l2(x)
        return out, state


def hooked_leak():
    """An honest net with a forward hook that adds a function of s_t to its output."""
    net = HonestMLP()
    net.register_forward_hook(lambda _m, args, out: (out[0] + torch.sin(args[0][:, :2]), out[1]))
    return net


class DelayedActionMLP(HonestMLP):
    """Reads its last action one tick late (a latch of its own): a_(t-2) through one layer."""

    last_action_dim, num_last_actions = 2, 1
    architecture = dict(HonestMLP.architecture, action_layers=(1,), num_last_actions=1)

    def __init__(self):
        super().__init__()
        self.la = nn.Linear(2, 2)

    def initial_state(self, batch_size):
        return {**super().initial_state(batch_size), "act": torch.zeros(batch_size, 2, dtype=self.l1.weight.dtype)}

    def forward(self, obs, state, last_action):
        out, new_state, _ = self.honest(obs, {"obs": state["obs"]})
        new_state["act"] = last_action.to(out.dtype)
        return out + self.la(state["act"]), new_state


LEAKS = {"functional relu on s_t": FunctionalReluLeak, "step function of s_t": StepFunctionLeak,
         "s_t in train mode only": TrainingOnlyLeak, "s_t written to a buffer in place": InPlaceBufferLeak,
         "s_t at the episode's first tick": EpisodeStartLeak, "a hook adding sin(s_t)": hooked_leak}


@pytest.mark.parametrize("name", list(LEAKS))
@pytest.mark.parametrize("dag", [None, False])
def test_audit_catches_a_net_whose_output_moves_with_the_current_observation(name, dag):
    net = LEAKS[name]()
    with pytest.raises(DelayConstraintError, match=r"s_\(t-0\)"):
        minirt.audit(net, dag=dag)
    report = minirt.audit(net, dag=dag, raise_on_failure=False)
    assert not report.ok
    assert any("moves with s_(t-0)" in line for line in report.disagreements) or \
        any(k == 0 for k, _ in report.violations)
    assert minirt.audit(HonestMLP(), dag=dag).ok  # the same net without its leak passes


@pytest.mark.parametrize("make,op", [(RootParameterLeak, r"parameters \['w'\] of the net itself"),
                                     (BufferWeightLeak, "layers crossed by matmul"),
                                     (FunctionalConvLeak, "layers crossed by conv2d")])
@pytest.mark.parametrize("dag", [None, False])
def test_audit_refuses_a_layer_it_cannot_count(make, op, dag):
    with pytest.raises(ValueError, match=op):
        minirt.audit(make(), dag=dag)


def test_the_functional_relu_leak_is_seen_by_the_dependence_reading_only():
    report = minirt.audit(FunctionalReluLeak(), dag=False, raise_on_failure=False)
    assert report.paths == {1: (1,)}  # the linear reading sees only the honest path, as the old audit did
    assert report.moves_with == [0, 1]
    assert report.disagreements[0].startswith("eval mode, ticks 0-")


def test_a_net_reading_its_last_action_one_tick_late_keeps_the_constraint_but_not_its_dag():
    net = DelayedActionMLP()
    report = minirt.audit(net, dag=False)  # a_(t-2) through one layer: allowed (floor(2/1) = 2)
    assert report.ok and report.action_paths == {2: (1,)} and report.action_moves_with == [2]
    with pytest.raises(DelayConstraintError, match=r"a_\(t-1\): module \(\) vs DAG \(1,\)"):
        minirt.audit(net)


def test_the_audit_leaves_the_module_as_it_was():
    net = TrainingOnlyLeak().eval()
    before = {k: v.clone() for k, v in net.state_dict().items()}
    minirt.audit(net, raise_on_failure=False)
    assert not net.training and all(torch.equal(v, before[k]) for k, v in net.state_dict().items())
    honest = HonestMLP()
    state = torch.random.get_rng_state()
    minirt.audit(honest)
    assert torch.equal(state, torch.random.get_rng_state())


@pytest.mark.parametrize("delta", [1, 2, "3/2"])
def test_several_layers_a_tick_at_a_delta_of_one_or_more_follow_the_dag(delta):
    # two layers a tick at δ >= 1: a tick lasts 2 δ env steps, the observation crosses both in it
    net = PipelinedMLP(3, 2, hidden=6, num_layers=4, layers_per_tick=2, skip="proj-to-action")
    report = minirt.audit(net, delta=delta, horizon=8)
    assert report.ok and report.paths == report.dag_paths
    assert report.paths == PipelineDAG.from_net(net, delta=delta).path_depths()


def test_the_audit_reads_a_net_at_the_timing_it_was_built_for():
    from minirt.timing import Timing

    # the sequential agent's actor: all N layers in one tick of N δ env steps
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, timing=Timing.sequential(2, 3))
    report = minirt.audit(net)
    assert report.ok and report.delta == 2 and report.paths == report.dag_paths == {6: (3,)}
    # an integer δ of one layer a tick: the lags in env steps are δ times the ticks
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, skip="proj-to-action", timing=Timing.pipelined(3, 3))
    assert minirt.audit(net).paths == {3: (1,), 6: (2,), 9: (3,)}
    # a random timing has no fixed clock: the audit asks for one instead of reading the net at 1/m
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, timing=Timing.pipelined({2: 0.5, 3: 0.5}, 3))
    with pytest.raises(ValueError, match="random tick lengths.*pass delta="):
        minirt.audit(net)
    with pytest.raises(ValueError, match="fixed delta"):
        minirt.audit(net, delta={1: 0.5, 2: 0.5})
    assert minirt.audit(net, delta=2).paths == {6: (3,)}
    # the DAG the net declares is read at the same timing
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, timing=Timing.pipelined(2, 3))
    assert PipelineDAG.from_net(net).delta == 2 and PipelineDAG.from_net(net).timing == net.timing


@pytest.mark.parametrize("delta,layers_per_tick", [("1/4", 4), ("1/5", 5), (1, 5), (2, 4)])
def test_more_layers_a_tick_than_the_net_has_is_read_as_the_net_runs(delta, layers_per_tick):
    # m > N: all N layers in one tick of m δ env steps, the DAG keeping m as given (as the net runs it)
    net = PipelinedMLP(3, 2, hidden=6, num_layers=3, layers_per_tick=layers_per_tick)
    report = minirt.audit(net, delta=delta)
    dag = PipelineDAG.from_net(net, delta=delta)
    assert dag.timing == minirt.Timing(delta, 3, layers_per_tick) and report.ok and report.paths == report.dag_paths


def test_the_audits_own_arguments_are_checked():
    net = PipelinedMLP(3, 2, hidden=6, num_layers=2)
    for dag in (True, "x", 3):
        with pytest.raises(ValueError, match="dag must be"):
            minirt.audit(net, dag=dag)
    with pytest.raises(ValueError, match="seed must be"):
        minirt.audit(net, seed=10**100)
    with pytest.raises(ValueError, match="raise_on_failure"):
        minirt.audit(net, raise_on_failure="no")
    import numpy as np

    assert minirt.audit(net, seed=np.int64(3)).ok
