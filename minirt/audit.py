"""The dependence audit: which observations reach an output, through how many layers.

Measured on the real torch module, independent of how it was built, by two readings:

**What the output moves with** (the module as it runs). The module itself, in its own dtype,
in train mode and in eval mode, is run tick by tick at batch 1 from ``initial_state(1)`` on
random observations and last actions (with ``reset`` true at tick 0 if its ``forward`` takes
one, as the agents call it): once as drawn, then once for every source, the observation of one
tick (or one action slot at one tick) drawn again. Every run starts from a fresh copy of the
module with torch's random generator seeded alike, so dropout or any other draw repeats. The
output of tick t depends on the source of tick tau where it changes at all. A second reading:
autograd gradients of every output with respect to every earlier input, on a float64 copy, in
both modes. A dependence is counted where either reading sees one. A minirt net acts through its
stacked tick (``fast_tick``: one batched product per group of equal layers, at batch 1 without
gradients), which the perturbation reading therefore runs; the gradient reading and the depths below
run its per-layer path, and the audit fails where the two paths compute different outputs.

**Through how many layers** (the depths). The module is copied to float64 and made linear:

1. ReLU-like activations become identity, max-pooling becomes average pooling over the same
   windows, an LSTM cell keeps its input-to-cell path ``c' = (c + W_g [x, h]) / 2, h' = c' / 2``
   (every gate is fed by the same inputs as ``g``, so this keeps the dependence structure; the
   net's LSTM stage calls such a stand-in cell tick by tick, where for an ``nn.LSTMCell`` it
   computes the same equations with the input's projection batched over the ticks, tested equal
   in ``tests/test_nets.py``);
2. every sample gets a *depth axis*: the batch holds D+1 copies, copy d carrying the part of
   each activation that crossed exactly d weight layers. A forward hook on every ``Linear``,
   ``Conv`` and LSTM cell moves its output one copy up;
3. a second batch axis holds one group per source: group tau sees a random observation at tick
   tau and zeros elsewhere. Run ticks 0..H from zero state; a nonzero copy d of group tau in the
   output at tick t means a path from ``s_{t-k}`` (k = t - tau) through d weight layers.

With zero biases the linearised network is linear, so a missing path gives an exact zero and an
existing one a nonzero value (for all but a measure-zero set of weights). This is the polynomial
in z of the scaling method (every weight times z), its coefficients kept apart instead of
fitted. If a path crossed more layers than the copies allow, the top copy fills and the
measurement repeats with more copies. A matrix product or convolution called outside a
``Linear``, ``Conv`` or LSTM cell module (``F.linear`` on a bare parameter, ``x @ w``) would cross
a layer that no hook counts: the linear reading refuses it by name, as it refuses parameters
held by a module it does not know.

Action inputs are measured the same way: a net with ``last_action_dim > 0`` reads, at tick tau,
the actions of ticks tau-1 ... tau-K (``num_last_actions = K`` slots, most recent first); the
source (tau, p) is slot p at tick tau, the action ``a_{tau-1-p}``, of lag ``t - tau + 1 + p``
from the output at tick t.

:func:`audit` fails a net whose output, at any tick and in either mode, moves with ``s_t``; whose
linear reading has a path through more than ``floor(k/δ)`` layers; or whose two readings
disagree about which lags reach the output at some tick in some mode (the first sees a
dependence the second cannot count, such as a functional activation or a read made only in
train mode, or the second a path the module does not use).
"""

from __future__ import annotations

import copy
import inspect
import numbers
from dataclasses import dataclass, field
from fractions import Fraction

import torch
from torch import nn
from torch.overrides import TorchFunctionMode

from .dag import DelayConstraintError, PipelineDAG, net_delta
from .timing import Timing, allowed_layers

__all__ = ["observation_lags", "measure_paths", "audit", "AuditReport", "INPUTS"]

INPUTS = ("observation", "action")
"""What :func:`measure_paths` traces to the output, the observations or the agent's last actions."""

_ACTIVATIONS = (nn.ReLU, nn.ReLU6, nn.LeakyReLU, nn.ELU, nn.SELU, nn.GELU, nn.SiLU, nn.Mish,
                nn.Tanh, nn.Sigmoid, nn.Softplus, nn.Hardtanh, nn.Dropout)
_WEIGHTED = (nn.Linear, nn.Conv1d, nn.Conv2d, nn.Conv3d)
# torch functions that cross a weight layer: outside a hooked module the linear reading cannot count them
_LAYER_OPS = frozenset({
    "linear", "bilinear", "matmul", "__matmul__", "__rmatmul__", "mm", "bmm", "addmm", "addbmm", "baddbmm",
    "addmv", "addr", "mv", "einsum", "tensordot", "inner", "dot", "vdot", "outer", "ger", "kron",
    "chain_matmul", "multi_dot", "conv1d", "conv2d", "conv3d", "conv_transpose1d", "conv_transpose2d",
    "conv_transpose3d", "conv_tbc", "lstm_cell", "gru_cell", "rnn_tanh_cell", "rnn_relu_cell", "lstm", "gru",
    "rnn_tanh", "rnn_relu", "fold", "unfold", "embedding", "embedding_bag", "scaled_dot_product_attention",
    "multi_head_attention_forward"})


class _LinearLSTMCell(nn.Module):
    """The input-to-cell path of an ``nn.LSTMCell``, made linear (see the module docstring)."""

    def __init__(self, cell: nn.LSTMCell, shift):
        super().__init__()
        hsz = cell.hidden_size
        self.w_ih = cell.weight_ih[2 * hsz:3 * hsz].detach()
        self.w_hh = cell.weight_hh[2 * hsz:3 * hsz].detach()
        self.shift = shift

    def forward(self, x, hc):
        h, c = hc
        g = self.shift(x @ self.w_ih.T + h @ self.w_hh.T)
        c = 0.5 * c + 0.5 * g
        return 0.5 * c, c


class _LayerOpsOutsideLayers(TorchFunctionMode):
    """Records the layer-crossing torch functions called while no weight module is running."""

    def __init__(self):
        super().__init__()
        self.inside = 0
        self.found: list[str] = []

    def enter(self, *_):
        self.inside += 1

    def leave(self, *_):
        self.inside -= 1

    def __torch_function__(self, func, types, args=(), kwargs=None):
        name = getattr(func, "__name__", "")
        if not self.inside and name in _LAYER_OPS and name not in self.found:
            self.found.append(name)
        return func(*args, **(kwargs or {}))


def _linearise(module: nn.Module, shift, watch: _LayerOpsOutsideLayers, path: str = "") -> int:
    """Make ``module`` linear in place and hook its weight layers; returns how many."""
    count = 0
    for name, child in list(module.named_children()):
        where = f"{path}.{name}" if path else name
        if isinstance(child, _WEIGHTED):
            child.register_forward_pre_hook(watch.enter)
            child.register_forward_hook(lambda _m, _inp, out: shift(out))
            child.register_forward_hook(watch.leave)
            count += 1
        elif isinstance(child, nn.LSTMCell):
            cell = _LinearLSTMCell(child, shift)
            cell.register_forward_pre_hook(watch.enter)
            cell.register_forward_hook(watch.leave)
            setattr(module, name, cell)
            count += 1
        elif isinstance(child, (nn.MaxPool1d, nn.MaxPool2d)):
            cls = nn.AvgPool1d if isinstance(child, nn.MaxPool1d) else nn.AvgPool2d
            setattr(module, name, cls(child.kernel_size, child.stride, child.padding))
        elif isinstance(child, nn.AdaptiveMaxPool2d):
            setattr(module, name, nn.AdaptiveAvgPool2d(child.output_size))
        elif isinstance(child, nn.AdaptiveMaxPool1d):
            setattr(module, name, nn.AdaptiveAvgPool1d(child.output_size))
        elif isinstance(child, _ACTIVATIONS):
            setattr(module, name, nn.Identity())
        else:
            _refuse_own_parameters(child, where)
            count += _linearise(child, shift, watch, where)
    return count


def _refuse_own_parameters(module: nn.Module, where: str) -> None:
    own = [name for name, _ in module.named_parameters(recurse=False)]
    if own:
        held = f"{where!r} ({type(module).__name__})" if where else f"the net itself ({type(module).__name__})"
        raise ValueError(f"audit cannot attribute the parameters {own} of {held}; use Linear, Conv or "
                         "LSTMCell modules")


def _interface(net):
    """``(obs_shape, last_action_dim, slots, slot width)`` of a net with the minirt interface."""
    obs_shape = tuple(getattr(net, "obs_shape", None) or (net.obs_dim,))
    la_dim = getattr(net, "last_action_dim", 0) or 0
    slots = (getattr(net, "num_last_actions", 1) or 1) if la_dim else 0
    return obs_shape, la_dim, slots, (la_dim // slots if la_dim else 0)


def _sources(ticks: int, slots: int) -> list[tuple[str, int, int]]:
    """Every source of a run of ``ticks`` ticks: ``("s", tau, 0)`` the observation of tick tau,
    ``("a", tau, p)`` slot p of the last-action input at tick tau."""
    return [("s", tau, 0) for tau in range(ticks)] + [("a", tau, p) for tau in range(ticks) for p in range(slots)]


def _lag(source, tick: int) -> int:
    """The lag, in ticks, of ``source`` seen by the output of ``tick``."""
    kind, tau, p = source
    return tick - tau if kind == "s" else tick - tau + 1 + p


def _counted(source, horizon: int) -> bool:
    """Whether ``source`` is one the DAG has at ``horizon``: the DAG's first tick is the net's tick 1 (an
    observation given at tick 0 is read at tick 1), and it counts no action before it."""
    kind, tau, p = source
    return kind == "s" or tau - 1 - p >= 1


def _measure(net, horizon, budget, seed, train=False):
    """One linear reading with depth copies 0..budget+1: ``{(source, tick): depths}`` for every output tick,
    or None if a path went deeper."""
    copies, ticks = budget + 2, horizon + 1
    model = copy.deepcopy(net).double().train(train)
    if getattr(model, "fast_tick", False):  # layers are counted through their modules: the per-layer path
        model.fast_tick = False
    overflow = []
    watch = _LayerOpsOutsideLayers()

    def shift(out: torch.Tensor) -> torch.Tensor:
        parts = out.reshape(copies, -1, *out.shape[1:])
        overflow.append(bool(parts[-1].abs().max() > 0))
        return torch.cat([torch.zeros_like(parts[:1]), parts[:-1]]).reshape(out.shape)

    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("bias"):
                p.zero_()  # biases would fill every depth copy
        if not isinstance(model, _WEIGHTED):
            _refuse_own_parameters(model, "")
        _linearise(model, shift, watch)
        # batch layout (copy, group): group (s, tau) receives a random observation at tick tau only,
        # group (a, tau, p) a random action in slot p of the last-action input at tick tau only
        obs_shape, la_dim, slots, width = _interface(model)
        gen = torch.Generator().manual_seed(seed)
        groups = _sources(ticks, slots)
        batch = copies * len(groups)
        takes_reset = "reset" in inspect.signature(model.forward).parameters
        state = model.initial_state(batch)
        found = {}
        with watch:
            for tau in range(ticks):
                x = torch.zeros((copies, len(groups), *obs_shape), dtype=torch.float64)
                acts = torch.zeros((copies, len(groups), la_dim), dtype=torch.float64)
                for g, (kind, source_tick, slot) in enumerate(groups):
                    if source_tick != tau:
                        continue
                    if kind == "s":
                        x[0, g] = torch.rand(obs_shape, generator=gen, dtype=torch.float64) + 0.5
                    else:
                        acts[0, g, slot * width:(slot + 1) * width] = torch.rand(width, generator=gen,
                                                                                 dtype=torch.float64) + 0.5
                kwargs = {"last_action": acts.reshape(batch, la_dim)} if la_dim else {}
                if takes_reset:  # as the agents call it: true where an episode starts
                    kwargs["reset"] = torch.full((batch,), tau == 0)
                out, state = model(x.reshape(batch, *obs_shape), state, **kwargs)
                nonzero = _flat(out).reshape(copies, len(groups), -1).abs().amax(dim=-1) > 0  # (depth, group)
                for d, g in nonzero.nonzero().tolist():
                    if groups[g][1] <= tau:
                        found.setdefault((groups[g], tau), set()).add(d)
    if watch.found:
        raise ValueError(f"audit cannot count the layers crossed by {', '.join(watch.found)} called outside a "
                         f"Linear, Conv or LSTMCell module of {type(net).__name__}; build the net's weight layers "
                         "from those modules")
    if any(overflow):
        return None
    return found


def _linear_reading(net, horizon, seed=0, train=False):
    """``{(source, tick): depths}`` of the linearised net (see :func:`_measure`), with as many depth copies
    as the paths need."""
    weighted = sum(1 for m in net.modules() if isinstance(m, _WEIGHTED + (nn.LSTMCell,)))
    cap = weighted * (horizon + 1)  # no path can cross more weight layers than this
    # a feed-forward pipeline crosses each weight module at most once on a path; a recurrent one's paths grow
    # by a layer a tick. Start there; more copies follow if the top one fills
    recurrent = any(isinstance(m, nn.LSTMCell) for m in net.modules())
    budget = min(cap, max(weighted, 1) + (getattr(net, "layers_per_tick", 1) * (horizon + 1) if recurrent else 0))
    while True:
        found = _measure(net, horizon, budget, seed, train)
        if found is not None:
            return found
        if budget >= cap:
            raise ValueError("a path crosses more weight layers than the net has per tick; the audit "
                             "supports each weight module applied at most once per tick")
        budget = min(cap, 2 * budget)


def _flat(out) -> torch.Tensor:
    """The net's output as one ``(B, -1)`` tensor (a tensor, or a tuple or list of tensors)."""
    if isinstance(out, torch.Tensor):
        return out.reshape(out.shape[0], -1)
    if isinstance(out, (tuple, list)) and out and all(isinstance(o, torch.Tensor) for o in out):
        return torch.cat([o.reshape(o.shape[0], -1) for o in out], dim=1)
    raise ValueError(f"audit needs net(obs, state) to return (output, state) with a tensor output; got "
                     f"{type(out).__name__}")


def _floating_dtype(net) -> torch.dtype:
    for tensor in list(net.parameters()) + list(net.buffers()):
        if tensor.is_floating_point():
            return tensor.dtype
    return torch.get_default_dtype()


GRADIENT_SAMPLES = 16
"""Samples of the gradient reading, drawn at scales 1/4 ... 4 (a path closed by ReLUs at one input is open at others)."""


def _dependence_reading(net, horizon, seed=0, train=False) -> tuple[set, list[str]]:
    """``{(source, tick)}`` where the output of ``tick`` moves with ``source``: the union of the perturbation
    reading (the module in its own dtype, batch 1, one run per source) and the gradient reading (a float64
    copy); see the module docstring. Also a list of what differs between a net's stacked tick
    (``fast_tick``, how it acts; the perturbation reading runs it) and its per-layer path (which the
    gradient reading and the linear reading run), empty where they agree."""
    ticks = horizon + 1
    obs_shape, la_dim, slots, width = _interface(net)
    sources = _sources(ticks, slots)
    takes_reset = "reset" in inspect.signature(net.forward).parameters
    gen = torch.Generator().manual_seed(seed + 1)
    dtype = _floating_dtype(net)

    def draw(*shape, dt=dtype):
        return torch.randn(shape, generator=gen, dtype=torch.float64).to(dt)

    obs, acts = [draw(1, *obs_shape) for _ in range(ticks)], [draw(1, la_dim) for _ in range(ticks)]
    other_obs, other_acts = [draw(1, *obs_shape) for _ in range(ticks)], [draw(1, la_dim) for _ in range(ticks)]

    def inputs(t, changed):
        x, a = obs[t], acts[t]
        if changed is not None and changed[1] == t:
            if changed[0] == "s":
                x = other_obs[t]
            else:
                lo, hi = changed[2] * width, (changed[2] + 1) * width
                a = torch.cat([a[:, :lo], other_acts[t][:, lo:hi], a[:, hi:]], dim=1)
        kwargs = {"last_action": a} if la_dim else {}
        if takes_reset:
            kwargs["reset"] = torch.tensor([t == 0])
        return x, kwargs

    def run(changed, fast=True):
        model = copy.deepcopy(net).train(train)
        if not fast:
            model.fast_tick = False
        outs = []
        with torch.random.fork_rng(devices=[]), torch.no_grad():
            torch.manual_seed(seed)
            state = model.initial_state(1)
            for t in range(ticks):
                x, kwargs = inputs(t, changed)
                out, state = model(x, state, **kwargs)
                outs.append(_flat(out).clone())
        return outs

    base = run(None)
    paths_differ = []
    if getattr(net, "fast_tick", False):
        # the module acts through its stacked tick (as the agents act) while the linear reading counts
        # layers on its per-layer path: the two must compute the same outputs
        for t, (fast, slow) in enumerate(zip(base, run(None, fast=False))):
            if not torch.allclose(fast, slow, rtol=1e-4, atol=1e-6 * (1 + float(slow.abs().max())), equal_nan=True):
                paths_differ.append(f"{'train' if train else 'eval'} mode: the stacked tick and the per-layer path "
                                    f"disagree at tick {t} (by up to {float((fast - slow).abs().max()):.3g})")
                break
    moved = set()
    for source in sources:
        outs = run(source)
        for t in range(source[1], ticks):
            if not torch.isclose(outs[t], base[t], rtol=0, atol=0, equal_nan=True).all():
                moved.add((source, t))
    # the gradient reading: every output's gradient with respect to every input, in float64
    model = copy.deepcopy(net).double().train(train)
    for p in model.parameters():
        p.requires_grad_(False)
    # many samples at once, at scales from 1/4 to 4, so that each path is open in some of them
    scale = torch.linspace(-2, 2, GRADIENT_SAMPLES, dtype=torch.float64).exp2()

    def scaled(*shape):
        return (draw(GRADIENT_SAMPLES, *shape, dt=torch.float64) * scale.view(-1, *[1] * len(shape))).requires_grad_()

    xs = [scaled(*obs_shape) for _ in range(ticks)]
    avs = [scaled(la_dim) for _ in range(ticks)]
    with torch.random.fork_rng(devices=[]), torch.enable_grad():
        torch.manual_seed(seed)
        state = model.initial_state(GRADIENT_SAMPLES)
        outs = []
        for t in range(ticks):
            kwargs = {"last_action": avs[t]} if la_dim else {}
            if takes_reset:
                kwargs["reset"] = torch.full((GRADIENT_SAMPLES,), t == 0)
            out, state = model(xs[t], state, **kwargs)
            outs.append(_flat(out))
        for t, y in enumerate(outs):
            if not y.requires_grad:
                continue
            weights = torch.randn(y.shape, generator=gen, dtype=torch.float64)
            grads = torch.autograd.grad((y * weights).sum(), xs[:t + 1] + avs[:t + 1], allow_unused=True,
                                        retain_graph=True)
            for source in sources:
                kind, tau, p = source
                if tau > t:
                    continue
                g = grads[tau] if kind == "s" else grads[t + 1 + tau]
                if g is not None and kind == "a":
                    g = g[:, p * width:(p + 1) * width]
                if g is not None and bool((g != 0).any()):
                    moved.add((source, t))
    return moved, paths_differ


MAX_HORIZON = 512
"""The most ticks :func:`measure_paths` unrolls (or 4 N + 4 for a net of N layers, if that is more)."""


def _check_horizon(net, horizon):
    n = getattr(net, "num_layers", 4)
    horizon = 2 * n + 2 if horizon is None else horizon
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1; got {horizon!r}")
    longest = max(MAX_HORIZON, 4 * n + 4)
    if horizon > longest:  # the measurement unrolls horizon ticks with a copy per depth: memory ~ horizon^2
        raise ValueError(f"horizon must be at most {longest} ticks for a net of {n} layers (the default is "
                         f"{2 * n + 2}); got {horizon:,}")
    return horizon


def _at(found, horizon: int, kind: str) -> dict[int, tuple[int, ...]]:
    """``{lag: depths}`` of the output at tick ``horizon`` from the sources of ``kind`` the DAG counts."""
    paths: dict[int, set[int]] = {}
    for (source, tick), depths in found.items():
        if tick == horizon and source[0] == kind and _counted(source, horizon):
            paths.setdefault(_lag(source, tick), set()).update(depths)
    return {k: tuple(sorted(paths[k])) for k in sorted(paths)}


def measure_paths(net: nn.Module, horizon: int | None = None, seed: int = 0,
                  inputs: str = "observation") -> dict[int, tuple[int, ...]]:
    """``{lag k: sorted numbers of weight layers on the paths from s_{t-k}}`` for the output
    at tick ``horizon``, measured on ``net`` (in eval mode) started from zero state; with
    ``inputs="action"`` the paths from the agent's own last actions ``a_{t-k}`` instead (empty for
    a net without action input). This is the linear reading of the module docstring; :func:`audit`
    checks it against what the module's output moves with.

    ``net`` must follow the minirt interface (``initial_state``, ``net(obs, state)``, an
    ``obs_shape`` or ``obs_dim``; optionally ``last_action_dim`` and ``num_last_actions``) and
    build its computation from modules. Default horizon: ``2 * num_layers + 2`` ticks.
    """
    horizon = _check_horizon(net, horizon)
    if inputs not in INPUTS:
        raise ValueError(f"inputs must be one of {INPUTS}; got {inputs!r}")
    return _at(_linear_reading(net, horizon, seed), horizon, "s" if inputs == "observation" else "a")


def observation_lags(net: nn.Module, horizon: int | None = None) -> list[int]:
    """Sorted lags k (ticks; 0 = the current observation) whose observation influences the
    output of ``net``, measured on the module itself (see :func:`measure_paths`)."""
    return list(measure_paths(net, horizon))


@dataclass
class AuditReport:
    """Result of :func:`audit`. ``ok`` is true when there are no violations, disagreements or mismatches.

    ``paths``/``action_paths``: the linear reading's ``{lag: depths}`` at the last tick, in eval mode;
    ``moves_with``/``action_moves_with``: the lags the module's output moves with there, in either mode;
    ``violations``/``action_violations``: ``(lag, layers)`` over the limit at any tick, in either mode;
    ``disagreements``: where the two readings differ, one line each. Lags are in env steps.
    """
    paths: dict[int, tuple[int, ...]]
    dag_paths: dict[int, tuple[int, ...]] | None
    delta: Fraction
    violations: list[tuple[int, int]] = field(default_factory=list)   # (lag, layers)
    mismatch: str = ""
    action_paths: dict[int, tuple[int, ...]] = field(default_factory=dict)   # from a_{t-k}; empty: no action input
    dag_action_paths: dict[int, tuple[int, ...]] | None = None
    action_violations: list[tuple[int, int]] = field(default_factory=list)  # (lag, layers)
    moves_with: list[int] = field(default_factory=list)
    action_moves_with: list[int] = field(default_factory=list)
    disagreements: list[str] = field(default_factory=list)
    action_limits: dict[int, int] = field(default_factory=dict)   # lag -> most layers allowed from a_(t-lag)

    @property
    def ok(self) -> bool:
        return not (self.violations or self.action_violations or self.mismatch or self.disagreements)

    @property
    def lags(self) -> list[int]:
        return list(self.paths)

    def summary(self) -> str:
        """One line per lag: the lag, the layers on its paths, the allowed maximum; then what failed."""
        lines = []
        for name, paths, bad in (("s", self.paths, self.violations), ("a", self.action_paths, self.action_violations)):
            for k, depths in paths.items():
                limit = self.action_limits.get(k, allowed_layers(k, self.delta)) if name == "a" else \
                    allowed_layers(k, self.delta)
                flag = "" if not any(lag == k for lag, _ in bad) else "   <-- breaks L <= floor(k/δ)"
                if k == 0 and name == "s":
                    flag = "   <-- sees s_t"
                unit = "layer" if tuple(depths) == (1,) else "layers"
                lines.append(f"{name}_(t-{k}): through {', '.join(map(str, depths))} {unit} (allowed <= {limit}){flag}")
        shown = {(k, d) for k, ds in self.paths.items() for d in ds}
        for name, bad in (("s", self.violations), ("a", self.action_violations)):
            for k, d in bad:
                layers = "layer" if d == 1 else "layers"
                if name == "a":   # its limit depends on the tick where ticks end between steps
                    lines.append(f"a_(t-{k}): through {d} {layers} at some tick or mode   <-- breaks L <= floor(age/δ)")
                elif (k, d) not in shown:
                    lines.append(f"s_(t-{k}): through {d} {layers} at another tick or mode (allowed <= "
                                 f"{allowed_layers(k, self.delta)})   <-- breaks L <= floor(k/δ)")
        lines += self.disagreements
        if self.mismatch:
            lines.append(self.mismatch)
        lines.append("audit passed" if self.ok else "audit FAILED")
        return "\n".join(dict.fromkeys(lines))


MAX_DISAGREEMENTS_SHOWN = 4


def _compare(linear, moved, mode: str, clock) -> list[str]:
    """One line per (lag, direction) where the linear reading and the dependence reading differ."""
    lin = {key for key in linear}
    differ: dict[tuple, list[int]] = {}
    for key in lin ^ moved:
        source, tick = key
        lag = clock.lag(source, tick)
        differ.setdefault((source[0], lag, key in moved), []).append(tick)
    lines = []
    for (kind, lag, seen), ticks in sorted(differ.items()):
        at = f"tick {min(ticks)}" if len(set(ticks)) == 1 else f"ticks {min(ticks)}-{max(ticks)}"
        if seen:
            lines.append(f"{mode} mode, {at}: the output moves with {kind}_(t-{lag}), which no path of the linear "
                         "reading reaches (an op the audit cannot see, e.g. a functional activation)")
        else:
            lines.append(f"{mode} mode, {at}: the linear reading has a path from {kind}_(t-{lag}) that the "
                         "module's output does not move with")
    if len(lines) > MAX_DISAGREEMENTS_SHOWN:
        lines = lines[:MAX_DISAGREEMENTS_SHOWN] + [f"... and {len(lines) - MAX_DISAGREEMENTS_SHOWN} more "
                                                   "disagreements of the two readings"]
    return lines


class _Clock:
    """The env steps of a module's calls, by the timing model of :class:`minirt.PipelineDAG` (the
    arithmetic is :class:`minirt.timing.Timing`'s): the module's call tau computes the DAG's tick tau - 1,
    so the observation given at call tau is ``s_floor(tau D)`` (a tick lasts ``D = layers_per_tick *
    delta`` steps) and the output of call t is the action of tick t - 1."""

    def __init__(self, timing: Timing):
        self.timing = timing

    def action_step(self, call: int) -> int:
        return self.timing.action_step(call - 1)

    def lag(self, source, call: int) -> int:
        """The lag in env steps of ``source`` (see :func:`_sources`) at the output of ``call``."""
        kind, tau, p = source
        seen = self.timing.observation_time(tau) if kind == "s" else self.action_step(tau - 1 - p)
        return self.action_step(call) - seen

    def allowed(self, source, call: int) -> int:
        """The most layers between ``source`` and the output of ``call``: floor(k/δ) for an observation
        s_(t-k); for a last action, floor(age/δ) with its age counted from when its call finished (the
        DAG's :meth:`~minirt.PipelineDAG.action_age`: k itself unless ticks end between steps)."""
        kind, tau, p = source
        if kind == "s":
            return self.timing.allowed_layers(self.lag(source, call))
        made = self.timing.finish_time(self.timing.num_layers, tau - 2 - p)
        return self.timing.allowed_layers(self.action_step(call) - made)


def _timing(net, dag, delta) -> Timing:
    """The :class:`minirt.timing.Timing` the audit reads the net at: the net's own (``net.timing``, the one
    a run built it for) unless ``delta`` or ``dag`` says otherwise, checked against what the net runs."""
    m = getattr(net, "layers_per_tick", 1)
    if delta is None:
        delta = dag.delta if isinstance(dag, PipelineDAG) else net_delta(net)
    timing = Timing(delta, getattr(net, "num_layers", 1), m)
    delta = timing.delta
    if timing.random:
        raise ValueError(f"the audit reads a net at a fixed delta; got random tick lengths {delta!r}")
    if isinstance(dag, PipelineDAG) and dag.delta != delta:
        raise ValueError(f"delta={delta} differs from the delta of dag ({dag.delta})")
    if delta < 1 and delta.numerator != 1:
        raise ValueError(f"delta must be >= 1 or 1/m to audit a module; got {delta}")
    if delta < 1 and delta != Fraction(1, m):
        raise ValueError(f"delta={delta} needs a net with layers_per_tick={delta.denominator}; this one has "
                         f"layers_per_tick={m} (it runs at delta=1/{m} or any delta >= 1)")
    return timing


def audit(net: nn.Module, horizon: int | None = None, dag: PipelineDAG | None = None,
          raise_on_failure: bool = True, delta=None, seed: int = 0) -> AuditReport:
    """Audit ``net`` against the delay constraint and against its DAG.

    Reads the module twice (see the module docstring), in train mode and in eval mode, at every
    tick 0..``horizon``: which observations and last actions its output moves with, and the paths
    from them with their numbers of layers (:func:`measure_paths`). It checks that no output
    moves with ``s_t``, that ``L(s_{t-k}, a_t) <= floor(k/δ)`` and ``L(a_{t-k}, a_t) <= floor(age/δ)``
    (the age of ``a_{t-k}`` counted from when its tick finished: k itself where ticks end on a step,
    see :meth:`minirt.PipelineDAG.action_age`), that the two readings agree, and compares the lags and
    depths at the last tick with ``dag`` (default: ``PipelineDAG.from_net(net, delta=delta)``; pass
    ``dag=False`` to skip). Raises :class:`minirt.DelayConstraintError` on any violation or difference
    unless ``raise_on_failure=False``.

    ``delta``: the neural execution time the net runs at, default that of ``dag`` if given, else that of
    the net's own timing (``net.timing``, a :class:`minirt.timing.Timing`: the one a run built it for),
    else 1/``net.layers_per_tick``. A net of m layers per tick may run at δ = 1/m or at any δ >= 1 (a
    tick lasts m δ env steps; an integer tick is how a run realises it, the env repeating each action:
    one layer a tick at an integer δ, or all N layers a tick for the sequential agent). Lags in the report are in env steps, by the DAG's timing model (with a
    fractional δ such as 3/2 they differ from tick to tick). ``seed`` draws the random inputs.

    ``net`` must follow the minirt interface (see :func:`measure_paths`): a plain module such as
    ``nn.Linear`` has no pipeline state to audit and is refused with a ``ValueError``, as is a
    net whose layers the linear reading cannot count.
    """
    missing = [name for name in ("initial_state",) if not callable(getattr(net, name, None))]
    if not (getattr(net, "obs_shape", None) or getattr(net, "obs_dim", None)):
        missing.append("obs_dim or obs_shape")
    if missing:
        raise ValueError(f"audit needs a pipelined module with the minirt interface (initial_state(batch), "
                         f"net(obs, state) -> (out, state), obs_dim or obs_shape); {type(net).__name__} lacks "
                         f"{', '.join(missing)}. Build it with minirt.PipelinedMLP / PipelinedCNN, or add these")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed < 2**63:
        raise ValueError(f"seed must be an integer in 0..2^63 - 1; got {seed!r}")
    seed = int(seed)
    if not (dag is None or dag is False or isinstance(dag, PipelineDAG)):
        raise ValueError(f"dag must be a minirt.PipelineDAG, None (the net's own) or False (no comparison); "
                         f"got {dag!r}")
    if not isinstance(raise_on_failure, bool):
        raise ValueError(f"raise_on_failure must be True or False; got {raise_on_failure!r}")
    timing = _timing(net, dag, delta)
    delta = timing.delta
    h = _check_horizon(net, horizon)
    clock = _Clock(timing)

    def over(found, kind):
        bad = set()
        for (source, tick), depths in found.items():
            if source[0] == kind:
                k, limit = clock.lag(source, tick), clock.allowed(source, tick)
                bad |= {(k, d) for d in depths if k == 0 or d > limit}
        return bad

    def at_end(found, kind):
        paths: dict[int, set[int]] = {}
        for (source, tick), depths in found.items():
            if tick == h and source[0] == kind and _counted(source, h):
                paths.setdefault(clock.lag(source, tick), set()).update(depths)
        return {k: tuple(sorted(paths[k])) for k in sorted(paths)}

    violations, action_violations, disagreements, moves = set(), set(), [], set()
    for mode in ("eval", "train"):
        linear = _linear_reading(net, h, seed, train=mode == "train")
        moved, paths_differ = _dependence_reading(net, h, seed, train=mode == "train")
        disagreements += paths_differ
        if mode == "eval":
            paths, action_paths = at_end(linear, "s"), at_end(linear, "a")
            action_sources = [key for key in linear if key[0][0] == "a"]
        violations |= over(linear, "s")
        action_violations |= over(linear, "a")
        disagreements += _compare(linear, moved, mode, clock)
        moves |= {(source, tick) for source, tick in moved if tick == h and _counted(source, h)}

    def moved_lags(kind):
        return sorted({clock.lag(source, tick) for source, tick in moves if source[0] == kind})

    dag_paths, dag_action_paths, mismatch = None, None, ""
    if dag is not False:
        if dag is None:
            if not hasattr(net, "architecture"):
                raise ValueError("net declares no `architecture`; pass dag=PipelineDAG(...) to compare "
                                 "with, or dag=False to check the constraint only")
            dag = PipelineDAG.from_net(net, delta=delta, horizon=clock.action_step(h + 1) + 1)
        step = clock.action_step(h)
        dag_paths, dag_action_paths = dag.path_depths(step), dag.action_path_depths(step)
        diff = []
        for name, module_found, dag_found in (("s", paths, dag_paths), ("a", action_paths, dag_action_paths)):
            diff += [f"{name}_(t-{k}): module {module_found.get(k, ())} vs DAG {dag_found.get(k, ())}"
                     for k in sorted(set(module_found) | set(dag_found)) if module_found.get(k) != dag_found.get(k)]
        if diff:
            mismatch = f"module and {dag!r} disagree: " + "; ".join(diff)
    action_limits = {clock.lag(source, h): clock.allowed(source, h) for source, tick in action_sources
                     if tick == h and _counted(source, h)}
    report = AuditReport(paths, dag_paths, delta, sorted(violations), mismatch, action_paths, dag_action_paths,
                         sorted(action_violations), moved_lags("s"), moved_lags("a"), disagreements,
                         {k: action_limits[k] for k in sorted(action_limits)})
    if raise_on_failure and not report.ok:
        raise DelayConstraintError(f"audit of {type(net).__name__} failed:\n{report.summary()}")
    return report
