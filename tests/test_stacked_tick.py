"""The stacked tick (``fast_tick``: each group of equal layers in one batched product, how the agents act)
against the per-layer reference path, for every skip, depth, width, action input and reset pattern."""
import copy
import itertools

import pytest
import torch

import minirt
from minirt import PipelinedCNN, PipelinedMLP
from minirt.skips import SKIPS

SHAPES = [(5, 2), (8, 8)]  # (obs_dim, out_dim) with hidden 8: the first and last layers apart, or stacked too


def pair(obs_dim, out_dim, num_layers, skip, last_actions, dtype, layers_per_tick=1, integer=False, seed=0):
    """A net and its copy on the per-layer path; with ``integer`` every weight a small integer, so that
    every sum is exact in float64 and the two paths must agree to the last bit whatever their order."""
    torch.manual_seed(seed)
    net = PipelinedMLP(obs_dim, out_dim, hidden=8, num_layers=num_layers, skip=skip,
                       last_action_dim=3 * last_actions, num_last_actions=max(last_actions, 1),
                       layers_per_tick=layers_per_tick).to(dtype)
    if integer:
        with torch.no_grad():
            for p in net.parameters():
                p.copy_(torch.randint(-2, 3, p.shape))
    ref = copy.deepcopy(net)
    ref.fast_tick = False
    return net, ref


def inputs(net, ticks, batch, dtype, integer, seed=1):
    gen = torch.Generator().manual_seed(seed)
    draw = (lambda *s: torch.randint(-3, 4, s, generator=gen).to(dtype)) if integer else \
        (lambda *s: torch.randn(s, generator=gen, dtype=torch.float64).to(dtype))
    for t in range(ticks):
        reset = torch.tensor([t == 3, False, t % 2 == 0][:batch])
        kwargs = {"last_action": draw(batch, net.last_action_dim)} if net.last_action_dim else {}
        yield draw(batch, net.obs_dim), reset, kwargs


def run_both(net, ref, dtype, integer, ticks=7, batch=3):
    outs, ref_outs = [], []
    state, ref_state = net.initial_state(batch), ref.initial_state(batch)
    with torch.no_grad():
        for obs, reset, kwargs in inputs(net, ticks, batch, dtype, integer):
            out, state = net(obs, state, reset=reset, **kwargs)
            ref_out, ref_state = ref(obs, ref_state, reset=reset, **kwargs)
            outs.append(out)
            ref_outs.append(ref_out)
    return torch.stack(outs), torch.stack(ref_outs), state, ref_state


CASES = list(itertools.product(SKIPS, (1, 2, 3, 5), SHAPES, (0, 2)))


@pytest.mark.parametrize("skip, num_layers, shape, last_actions", CASES)
def test_the_stacked_tick_is_the_per_layer_path_to_the_last_bit_in_exact_arithmetic(skip, num_layers, shape,
                                                                                      last_actions):
    net, ref = pair(*shape, num_layers, skip, last_actions, torch.float64, integer=True)
    out, ref_out, state, ref_state = run_both(net, ref, torch.float64, integer=True)
    assert net._stackable and getattr(net, "_plan", None) is not None   # the stacked tick ran
    assert torch.equal(out, ref_out)
    assert state.keys() == ref_state.keys() and all(torch.equal(state[k], ref_state[k]) for k in state)


@pytest.mark.parametrize("skip, num_layers, shape, last_actions", CASES)
def test_the_stacked_tick_is_the_per_layer_path_in_float64_and_float32(skip, num_layers, shape, last_actions):
    for dtype, tol in ((torch.float64, 1e-12), (torch.float32, 1e-5)):
        net, ref = pair(*shape, num_layers, skip, last_actions, dtype)
        out, ref_out, _, _ = run_both(net, ref, dtype, integer=False)
        assert torch.allclose(out, ref_out, rtol=tol, atol=tol), (dtype, float((out - ref_out).abs().max()))


@pytest.mark.parametrize("delta_layers", [2, 3])
def test_nets_of_several_layers_per_tick_and_lstm_nets_keep_the_per_layer_path(delta_layers):
    net, ref = pair(5, 2, 4, "proj-to-action", 1, torch.float64, layers_per_tick=delta_layers)
    out, ref_out, _, _ = run_both(net, ref, torch.float64, integer=False)
    assert not net._stackable and torch.equal(out, ref_out)
    lstm = PipelinedMLP(5, 2, hidden=8, num_layers=3, lstm=True)
    assert not lstm._stackable


def test_the_stacked_tick_follows_the_weights_an_optimizer_changes_and_a_move_to_another_dtype():
    net, ref = pair(8, 8, 4, "proj-from-obs", 1, torch.float32)
    obs, state = torch.randn(2, 8), net.initial_state(2)
    act = torch.zeros(2, 3)
    with torch.no_grad():
        net(obs, state, last_action=act)                       # stacks the weights
    layers, weights_t, *_ = next(g for g in net._stack_groups() if 2 in g[0])
    assert layers == (2, 3, 4)                     # the layers that read (h, obs) and the last actions
    third = net.layers[2].op.weight                # layer 3's weight: a view into the group's stack
    assert third.data_ptr() == weights_t.data_ptr() + third.numel() * third.element_size()
    opt = torch.optim.Adam(net.parameters(), lr=0.1)
    out, _ = net(obs, state, last_action=act)                  # with gradients: the per-layer path
    out.sum().backward()
    opt.step()
    ref.load_state_dict(net.state_dict())
    with torch.no_grad():
        fast, _ = net(obs, state, last_action=act)
        slow, _ = ref(obs, ref.initial_state(2), last_action=act)
    assert torch.allclose(fast, slow, atol=1e-6)
    # cut a connection in place, then move to float64: both reach the stacked tick
    net.zero_source(3, 0)
    ref.zero_source(3, 0)
    net.double()
    ref.double()
    x = obs.double()
    with torch.no_grad():
        fast, _ = net(x, net.initial_state(2), last_action=act.double())
        slow, _ = ref(x, ref.initial_state(2), last_action=act.double())
    assert fast.dtype == torch.float64 and torch.allclose(fast, slow, atol=1e-12)
    # a replaced weight is read again
    with torch.no_grad():
        net.layers[2].op.weight = torch.nn.Parameter(torch.zeros_like(net.layers[2].op.weight))
        ref.layers[2].op.weight = torch.nn.Parameter(torch.zeros_like(ref.layers[2].op.weight))
        fast, _ = net(x, net.initial_state(2), last_action=act.double())
        slow, _ = ref(x, ref.initial_state(2), last_action=act.double())
    assert torch.allclose(fast, slow, atol=1e-12)


def test_a_state_is_checked_again_once_changed_and_a_state_of_another_dtype_takes_the_per_layer_path():
    net = PipelinedMLP(4, 2, hidden=8, num_layers=3)
    with torch.no_grad():
        _, state = net(torch.randn(1, 4), net.initial_state(1))
        assert type(state) is dict and net._state_ready(state, torch.zeros(1, 4))   # the one just returned
        state["h1"] = torch.zeros(1, 5)                         # a latch of the wrong width
        with pytest.raises(ValueError, match=r"state\['h1'\] has shape \(1, 5\)"):
            net(torch.randn(1, 4), state)
        _, state = net(torch.randn(1, 4), net.initial_state(1))
        del state["h2"]
        with pytest.raises(ValueError, match="another net"):
            net(torch.randn(1, 4), state)
        doubled = {k: v.double() for k, v in net.initial_state(1).items()}
        out, _ = net(torch.randn(1, 4), doubled)                # read as the per-layer path does
        assert out.dtype == torch.float32
        with pytest.raises(ValueError, match="another net"):
            net(torch.randn(1, 4), PipelinedMLP(4, 2, hidden=8, num_layers=2).initial_state(1))
        with pytest.raises(ValueError, match="last_action given"):
            net(torch.randn(1, 4), net.initial_state(1), last_action=torch.zeros(1, 2))


def test_a_tick_with_gradients_or_in_autocast_takes_the_per_layer_path():
    net = PipelinedMLP(4, 2, hidden=8, num_layers=3)
    out, state = net(torch.randn(1, 4), net.initial_state(1))
    assert out.requires_grad and getattr(net, "_plan", None) is None and "_ticked" not in net.__dict__
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        out, _ = net(torch.randn(1, 4), net.initial_state(1))
    assert out.dtype == torch.bfloat16 and getattr(net, "_plan", None) is None


def test_the_audit_fails_a_net_whose_stacked_tick_differs_from_its_layers():
    class Drifting(PipelinedMLP):
        def _stacked_tick(self, x, state, keep, act):
            out, new_state = super()._stacked_tick(x, state, keep, act)
            return out * 1.01, new_state

    honest = PipelinedMLP(4, 2, hidden=8, num_layers=3, skip="proj-to-action")
    assert minirt.audit(honest).ok
    report = minirt.audit(Drifting(4, 2, hidden=8, num_layers=3, skip="proj-to-action"), raise_on_failure=False)
    assert not report.ok
    assert any("the stacked tick and the per-layer path disagree" in d for d in report.disagreements)


def test_cnn_nets_keep_the_per_layer_path():
    net = PipelinedCNN((10, 10, 4), 3, skip="proj-to-action-res", channels=(4, 4), strides=(1, 1), hidden=16)
    assert not net._stackable
    with torch.no_grad():
        out, _ = net(torch.rand(2, 10, 10, 4), net.initial_state(2))
    assert out.shape == (2, 3)


@pytest.mark.parametrize("skip, last_actions", [("none", 0), ("proj-to-action", 2), ("proj-to-action-res", 0)])
def test_ticks_chained_without_resets_take_the_short_way_and_agree_with_the_per_layer_path(skip, last_actions):
    net, ref = pair(8, 8, 4, skip, last_actions, torch.float64, integer=True)
    state, ref_state = net.initial_state(3), ref.initial_state(3)
    with torch.no_grad():
        for obs, _, kwargs in inputs(net, 6, 3, torch.float64, integer=True):
            out, state = net(obs, state, **kwargs)
            ref_out, ref_state = ref(obs, ref_state, **kwargs)
            assert torch.equal(out, ref_out)
        assert all(torch.equal(state[k], ref_state[k]) for k in ref_state)
        if last_actions:  # the short way checks the last action as the long one does
            with pytest.raises(ValueError, match="last_action must have shape"):
                net(obs, state, last_action=torch.zeros(3, 2, dtype=torch.float64))


def test_what_the_short_way_does_not_cover_takes_the_checked_way():
    net = PipelinedMLP(4, 2, hidden=8, num_layers=3)
    obs = torch.randn(2, 4)
    with torch.no_grad():
        _, state = net(obs, net.initial_state(2))
        _, state = net(obs, state)                      # the short way
        with pytest.raises(ValueError, match=r"batch size 3"):
            net(torch.randn(3, 4), state)               # another batch: the state is checked
        with pytest.raises(ValueError, match=r"obs_dim=4"):
            net(torch.randn(2, 5), state)
        out, _ = net(obs.numpy(), state)                # a numpy observation is converted
        assert out.dtype == torch.float32
        out, _ = net(obs.double(), state)               # converted to the net's dtype
        assert out.dtype == torch.float32
    out, _ = net(obs, state)                            # with gradients: the per-layer path
    assert out.requires_grad
    with torch.no_grad():
        _, state = net(obs, state)
        net.fast_tick = False
        calls = []
        original = net._stacked_tick
        net._stacked_tick = lambda *a: calls.append(1) or original(*a)
        net(obs, state)
        assert not calls                                # fast_tick turned off after a tick is obeyed
        net.fast_tick = True
        net(obs, state)
        assert calls
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out, _ = net(obs, state)                    # in autocast: the per-layer path, in bfloat16
        assert out.dtype == torch.bfloat16
        _, state = net(obs, state)
        net.double()                                    # the state is float32, the net float64 now
        out, _ = net(obs, state)
        assert out.dtype == torch.float64


@pytest.mark.parametrize("torch_has_the_one_question", [True, False])
def test_the_short_way_sees_autocast_with_or_without_torchs_one_question(monkeypatch, torch_has_the_one_question):
    """The short way asks torch once whether autocast is on anywhere; where torch lacks that question it
    asks about the CPU and CUDA. Either way a tick in autocast after a stacked tick runs in bfloat16."""
    from minirt import nets

    if not torch_has_the_one_question:
        monkeypatch.setattr(nets, "_ANY_AUTOCAST", None)
    net = minirt.PipelinedMLP(4, 2, hidden=8, num_layers=3)
    obs = torch.randn(2, 4)
    with torch.no_grad():
        _, state = net(obs, net.initial_state(2))
        assert not nets._any_autocast()
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert nets._any_autocast()
            out, _ = net(obs, state)
    assert out.dtype == torch.bfloat16
