import itertools

import pytest
import torch

import minirt
from minirt import PipelinedCNN, PipelinedMLP

SMALL_CNN = dict(channels=(4, 8, 8), hidden=16)


def small_mlp(**kw):
    kw.setdefault("hidden", 8)
    kw.setdefault("num_layers", 4)
    return PipelinedMLP(3, 2, **kw).double()


def small_cnn(obs_shape=(10, 10, 3), **kw):
    return PipelinedCNN(obs_shape, 4, **SMALL_CNN, **kw).double()


VARIANTS = list(itertools.product(minirt.SKIPS, (False, True), (0, 2), (1, 2)))


def step_all(net, obs, state, resets=None, last_actions=None):
    outs = []
    for t in range(obs.shape[0]):
        out, state = net(obs[t], state, reset=None if resets is None else resets[t],
                         last_action=None if last_actions is None else last_actions[t])
        outs.append(out)
    return torch.stack(outs), state


def random_inputs(net, T, B, obs_fn):
    obs = obs_fn(T, B)
    resets = torch.rand(T, B) < 0.25
    acts = torch.randn(T, B, net.last_action_dim, dtype=torch.float64) if net.last_action_dim else None
    return obs, resets, acts


@pytest.mark.parametrize("skip,lstm,last_action_dim,m", VARIANTS)
def test_mlp_unroll_equals_stepping(skip, lstm, last_action_dim, m):
    net = small_mlp(skip=skip, lstm=lstm, last_action_dim=last_action_dim, layers_per_tick=m)
    obs, resets, acts = random_inputs(net, 9, 3, lambda T, B: torch.randn(T, B, 3, dtype=torch.float64))
    for state in (net.initial_state(3), net.initial_state(3, obs=obs[0])):
        outs, s1 = net.unroll(obs, state, resets=resets, last_actions=acts)
        ref, s2 = step_all(net, obs, state, resets, acts)
        assert outs.shape == (9, 3, 2)
        torch.testing.assert_close(outs, ref, rtol=0, atol=1e-6)
        assert s1.keys() == s2.keys() == set(net.state_keys())
        for k in s1:
            torch.testing.assert_close(s1[k], s2[k], rtol=0, atol=1e-6)


@pytest.mark.parametrize("skip,lstm,last_action_dim,m", VARIANTS)
def test_last_output_equals_last_tick_of_unroll(skip, lstm, last_action_dim, m):
    for net, obs_fn in ((small_mlp(skip=skip, lstm=lstm, last_action_dim=last_action_dim, layers_per_tick=m),
                         lambda T, B: torch.randn(T, B, 3, dtype=torch.float64)),
                        (small_cnn(skip=skip, lstm=lstm, last_action_dim=last_action_dim, layers_per_tick=m),
                         lambda T, B: torch.rand(T, B, 10, 10, 3) > 0.5)):
        for T in (1, 2, 6):
            obs, resets, acts = random_inputs(net, T, 3, obs_fn)
            for state in (net.initial_state(3), net.initial_state(3, obs=obs[0])):
                outs, _ = net.unroll(obs, state, resets=resets, last_actions=acts)
                torch.testing.assert_close(net.last_output(obs, state, resets=resets, last_actions=acts),
                                           outs[-1], rtol=0, atol=1e-9)


def test_last_output_evaluates_one_tick_per_layer_of_a_vanilla_net():
    net = small_mlp(num_layers=4)
    seen = []
    for layer in net.layers:
        layer.register_forward_hook(lambda mod, inp, out: seen.append(out.shape[0]))
    net.last_output(torch.randn(10, 5, 3, dtype=torch.float64), net.initial_state(5))
    assert seen == [5, 5, 5, 5]  # B rows each, not T * B


@pytest.mark.parametrize("skip,lstm,last_action_dim,m", VARIANTS)
def test_cnn_unroll_equals_stepping(skip, lstm, last_action_dim, m):
    net = small_cnn(skip=skip, lstm=lstm, last_action_dim=last_action_dim, layers_per_tick=m)
    obs, resets, acts = random_inputs(net, 7, 2, lambda T, B: torch.rand(T, B, 10, 10, 3) > 0.5)
    outs, _ = net.unroll(obs, net.initial_state(2), resets=resets, last_actions=acts)
    ref, _ = step_all(net, obs, net.initial_state(2), resets, acts)
    torch.testing.assert_close(outs, ref, rtol=0, atol=1e-6)


def test_minigrid_cnn_shapes_and_uint8():
    net = PipelinedCNN((56, 56, 3), 7, strides=(4, 2, 1), skip="proj-to-action-res")
    assert net.num_layers == 5
    assert [s[1:] for s in net.shapes[:4]] == [(56, 56), (14, 14), (7, 7), (7, 7)]
    assert net.residual_layers == (3,)
    obs = torch.randint(0, 256, (4, 2, 56, 56, 3), dtype=torch.uint8)
    outs, state = net.unroll(obs, net.initial_state(2))
    assert outs.shape == (4, 2, 7) and outs.dtype == torch.float32
    # uint8 is scaled by 1/255: the same image as float in [0, 1] gives the same output
    outs_f, _ = net.unroll(obs.float() / 255, net.initial_state(2))
    torch.testing.assert_close(outs, outs_f)


def test_minatar_default_keeps_resolution():
    net = PipelinedCNN((10, 10, 4), 6)
    assert net.shapes[1:4] == ((32, 10, 10), (64, 10, 10), (64, 10, 10))
    assert net.shapes[4:] == ((512,), (6,))


def test_double_precision_works():
    net = PipelinedCNN((10, 10, 4), 6, **SMALL_CNN).double()
    out, state = net(torch.zeros(1, 10, 10, 4, dtype=torch.bool), net.initial_state(1))
    assert out.dtype == torch.float64 and state["obs"].dtype == torch.float64


@pytest.mark.parametrize("skip,lstm", list(itertools.product(minirt.SKIPS, (False, True))))
def test_autocast_keeps_activations_in_bf16(skip, lstm):
    # Inside torch.autocast the layers compute in bf16; the latches, masks and residual sums
    # between them must stay bf16 too (a float32 one would promote every concatenation).
    net = PipelinedCNN((10, 10, 3), 4, **SMALL_CNN, skip=skip, lstm=lstm)
    obs, resets, _ = random_inputs(net, 6, 3, lambda T, B: torch.rand(T, B, 10, 10, 3) > 0.5)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        outs, state = net.unroll(obs, net.initial_state(3, obs=obs[0].float()), resets=resets)
        ref, _ = step_all(net, obs, net.initial_state(3, obs=obs[0].float()), resets)
        again, _ = net.unroll(obs, state, resets=resets)
    assert outs.dtype == torch.bfloat16
    assert {k: v.dtype for k, v in state.items()} == {k: torch.bfloat16 for k in net.state_keys()}
    torch.testing.assert_close(outs, ref, rtol=0, atol=0)
    assert again.dtype == torch.bfloat16
    # outside autocast the same net computes in float32 again
    out32, state32 = net.unroll(obs, net.initial_state(3), resets=resets)
    assert out32.dtype == torch.float32 and all(v.dtype == torch.float32 for v in state32.values())


def test_vanilla_pipeline_output_is_instantaneous_pass_on_obs_n_ticks_ago():
    net = small_mlp(num_layers=4)
    obs = torch.randn(10, 2, 3, dtype=torch.float64)
    outs, _ = net.unroll(obs, net.initial_state(2))
    for t in range(4, 10):
        torch.testing.assert_close(outs[t], net.instantaneous(obs[t - 4]))


def test_initial_state_zero_and_from_obs():
    net = small_mlp(skip="proj-to-action-res")
    zero = net.initial_state(5)
    assert set(zero) == {"obs", "h1", "h2", "h3"}
    assert zero["obs"].shape == (5, 3) and zero["h2"].shape == (5, 8)
    assert all(bool((v == 0).all()) for v in zero.values())
    obs = torch.randn(5, 3, dtype=torch.float64)
    warm = net.initial_state(5, obs=obs)
    out, _ = net(obs, warm)
    torch.testing.assert_close(out, net.instantaneous(obs))
    # a constant input keeps a warm feed-forward pipeline at its fixed point
    outs, _ = net.unroll(obs.expand(6, 5, 3), warm)
    torch.testing.assert_close(outs, net.instantaneous(obs).expand(6, 5, 2))


def test_lstm_state_has_cell():
    net = small_mlp(lstm=True, num_layers=3)
    assert net.recurrent_layers == (2,)
    assert set(net.initial_state(2)) == {"obs", "h1", "h2", "c2"}


def test_reset_mask_restarts_only_that_env():
    net = small_mlp(lstm=True, skip="all")
    obs = torch.randn(8, 2, 3, dtype=torch.float64)
    resets = torch.zeros(8, 2, dtype=torch.bool)
    resets[5, 0] = True
    outs, _ = net.unroll(obs, net.initial_state(2), resets=resets)
    fresh, _ = net.unroll(obs[5:, :1], net.initial_state(1))
    torch.testing.assert_close(outs[5:, :1], fresh)            # env 0 restarted at tick 5
    untouched, _ = net.unroll(obs[:, 1:], net.initial_state(1))
    torch.testing.assert_close(outs[:, 1:], untouched)         # env 1 did not
    assert not torch.allclose(outs[5:, :1], outs[5:, :1] * 0 + untouched[5:])


def test_reset_state_zeroes_masked_rows():
    net = small_mlp()
    state = net.initial_state(3, obs=torch.randn(3, 3, dtype=torch.float64))
    new = net.reset_state(state, torch.tensor([True, False, True]))
    for k in state:
        assert bool((new[k][[0, 2]] == 0).all())
        torch.testing.assert_close(new[k][1], state[k][1])


class CallCounter:
    def __init__(self, net):
        self.calls = 0
        for layer in net.layers:
            module = layer.cell if hasattr(layer, "cell") else layer
            module.register_forward_hook(self)

    def __call__(self, *_):
        self.calls += 1


@pytest.mark.parametrize("skip", minirt.SKIPS)
def test_unroll_calls_each_layer_once(skip):
    net = small_mlp(skip=skip, num_layers=5)
    counter = CallCounter(net)
    net.unroll(torch.randn(50, 4, 3, dtype=torch.float64), net.initial_state(4))
    assert counter.calls == 5  # N batched calls for T = 50 ticks, not T x N


def test_unroll_loops_only_over_the_lstm_stage():
    net = small_mlp(lstm=True, num_layers=4)
    counter = CallCounter(net)  # hooks the LSTM stage's cell, which the unroll never calls as a module
    net.unroll(torch.randn(20, 2, 3, dtype=torch.float64), net.initial_state(2))
    assert counter.calls == 3  # the other 3 layers once each for T = 20 ticks


@pytest.mark.parametrize("precision", ["float64", "bf16 autocast"])
def test_lstm_stage_is_lstm_cell(precision):
    # _unroll_lstm projects every tick's input at once; the outputs and the last cell state must be
    # nn.LSTMCell's, tick by tick (resets included), to the rounding of a product over more rows
    torch.manual_seed(0)
    net = small_mlp(lstm=True, num_layers=4)
    if precision != "float64":
        net = net.float()
    (j,) = net.recurrent_layers
    layer, T, B = net.layers[j - 1], 7, 3
    src = torch.randn(T, B, layer.cell.input_size, dtype=next(net.parameters()).dtype)
    h0, c0 = torch.randn(B, layer.cell.hidden_size), torch.randn(B, layer.cell.hidden_size)
    keep = (torch.rand(T, B) > 0.3).to(src.dtype)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision != "float64"):
        cast = (lambda x: x.bfloat16()) if precision != "float64" else (lambda x: x.to(src.dtype))
        src, h0, c0, keep = cast(src), cast(h0), cast(c0), cast(keep)
        hs, c = net._unroll_lstm(layer, [src], None, h0, c0, keep)
        h, ref_c, ref = h0, c0, []
        for t in range(T):
            h, ref_c = layer.cell(src[t], (h * keep[t].unsqueeze(-1), ref_c * keep[t].unsqueeze(-1)))
            ref.append(h)
    assert hs.dtype == c.dtype == src.dtype
    torch.testing.assert_close(hs, torch.stack(ref))  # the dtype's default tolerance
    torch.testing.assert_close(c, ref_c)


@pytest.mark.parametrize("kwargs,word", [
    (dict(skip="residual"), "skip"),
    (dict(num_layers=0), "num_layers"),
    (dict(num_layers=2.0), "num_layers"),
    (dict(hidden=-1), "hidden"),
    (dict(layers_per_tick=0), "layers_per_tick"),
    (dict(last_action_dim=-1), "last_action_dim"),
    (dict(lstm=True, num_layers=1), "lstm"),
    (dict(lstm="yes"), "lstm"),
])
def test_mlp_bad_arguments(kwargs, word):
    with pytest.raises(ValueError, match=word):
        PipelinedMLP(3, 2, **kwargs)


@pytest.mark.parametrize("kwargs,word", [
    (dict(obs_shape=(10, 10)), "obs_shape"),
    (dict(obs_shape=(0, 10, 1)), "obs_shape"),
    (dict(obs_shape=(10, 10, 1), channels=(4, 0, 4)), "channels"),
    (dict(obs_shape=(10, 10, 1), strides=(1, 1)), "strides"),
    (dict(obs_shape=(10, 10, 1), skip="skip"), "skip"),
])
def test_cnn_bad_arguments(kwargs, word):
    with pytest.raises(ValueError, match=word):
        PipelinedCNN(out_dim=2, **kwargs)


def test_bad_call_arguments():
    net = small_mlp(last_action_dim=2)
    state = net.initial_state(2)
    x = torch.zeros(2, 3, dtype=torch.float64)
    with pytest.raises(ValueError, match="obs"):
        net(torch.zeros(2, 4), state, last_action=torch.zeros(2, 2))
    with pytest.raises(ValueError, match="last_actions"):
        net(x, state)
    with pytest.raises(ValueError, match="batch size"):
        net(torch.zeros(3, 3), state, last_action=torch.zeros(3, 2))
    with pytest.raises(ValueError, match="bool"):
        net(x, state, reset=torch.zeros(2), last_action=torch.zeros(2, 2))
    with pytest.raises(ValueError, match="state has latches"):
        net(x, {"obs": state["obs"]}, last_action=torch.zeros(2, 2))
    with pytest.raises(ValueError, match="batch_size"):
        net.initial_state(0)
    plain = small_mlp()
    with pytest.raises(ValueError, match="last_action_dim=0"):
        plain(x, plain.initial_state(2), last_action=torch.zeros(2, 2))


def test_zero_source_cuts_one_connection_of_the_output_layer():
    torch.manual_seed(0)
    net = PipelinedMLP(4, 2, hidden=8, num_layers=3, skip="proj-to-action")
    assert net.sources[2] == (2, 0, 1)  # columns 0:8 layer 2, 8:12 the observation, 12:20 layer 1
    before = net.layers[2].op.weight.clone()
    net.zero_source(3, 1)
    after = net.layers[2].op.weight
    assert (after[:, 12:20] == 0).all() and torch.equal(after[:, :12], before[:, :12])
    for layer, source, word in [(4, 0, "layer"), (0, 0, "layer"), (3, 3, "source"), (2, 0, "source")]:
        with pytest.raises(ValueError, match=word):
            net.zero_source(layer, source)
    cnn = PipelinedCNN((10, 10, 3), 4, skip="proj-to-action", channels=(4, 4), strides=(1, 1), hidden=8)
    with pytest.raises(ValueError, match="fully connected"):
        cnn.zero_source(1, 0)


def test_greedy_table_reads_the_action_from_the_two_older_states():
    from minirt.nets import greedy_table

    net = PipelinedMLP(3, 3, hidden=8, num_layers=2, skip="proj-to-action")
    assert net.sources[1] == (1, 0)   # the output layer reads layer 1 (8 wide), then the observation
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.layers[1].op.weight[:, 8:11] = torch.eye(3)   # the skip: the observation of tick t-1
    assert greedy_table(net, 3) == [[i] * 3 for i in range(3)]            # names s_(t-1)
    with torch.no_grad():
        net.layers[1].op.weight.zero_()
        net.layers[0].op.weight[:3] = torch.eye(3)        # layer 1 copies the observation ...
        net.layers[1].op.weight[:, :3] = torch.eye(3)     # ... and the output reads it a tick later
    assert greedy_table(net, 3) == [[0, 1, 2]] * 3                         # names s_(t-2)
    with pytest.raises(ValueError, match="obs_dim"):
        greedy_table(net, 4)
    with pytest.raises(ValueError, match="num_states"):
        greedy_table(net, 0)
