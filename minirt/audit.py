"""The dependence audit: which observations reach an output, through how many layers.

Measured on the real torch module, independent of how it was built. The method is exact:

1. copy the module to float64 and make it linear: ReLU-like activations become identity,
   max-pooling becomes average pooling over the same windows, an LSTM cell keeps its
   input-to-cell path ``c' = (c + W_g [x, h]) / 2, h' = c' / 2`` (every gate is fed by the
   same inputs as ``g``, so this keeps the dependence structure; the net's LSTM stage calls such
   a stand-in cell tick by tick, where for an ``nn.LSTMCell`` it computes the same equations with
   the input's projection batched over the ticks, tested equal in ``tests/test_nets.py``);
2. give every sample a *depth axis*: the batch holds D+1 copies, copy d carrying the part
   of each activation that crossed exactly d weight layers. A forward hook on every
   ``Linear``, ``Conv`` and LSTM cell moves its output one copy up;
3. a second batch axis holds one group per source tick: group tau sees a random
   observation at tick tau and zeros elsewhere. Run ticks 0..H from zero state; a nonzero
   copy d of group tau in the output at tick H means a path from ``s_{t-k}`` (k = H - tau)
   through d weight layers exists.

With zero biases the linearised network is linear, so a missing path gives an exact zero
and an existing one a nonzero value (for all but a measure-zero set of weights). This is
the polynomial in z of the scaling method (every weight times z), its coefficients kept
apart instead of fitted. If a path crossed more layers than the copies allow, the top
copy fills and the measurement repeats with more copies.

Action inputs are measured the same way (``inputs="action"``): a net with ``last_action_dim >
0`` reads, at tick tau, the actions of ticks tau-1 ... tau-K (``num_last_actions = K`` slots,
most recent first); group (tau, p) gets a random vector in slot p at tick tau only, which is
the action ``a_{tau-1-p}`` (of tick >= 1), of lag ``H - tau + 1 + p`` from the output at tick H.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from fractions import Fraction

import torch
from torch import nn

from .dag import DelayConstraintError, PipelineDAG
from .timing import allowed_layers, as_fraction

__all__ = ["observation_lags", "measure_paths", "audit", "AuditReport", "INPUTS"]

INPUTS = ("observation", "action")
"""What :func:`measure_paths` traces to the output, the observations or the agent's last actions."""

_ACTIVATIONS = (nn.ReLU, nn.ReLU6, nn.LeakyReLU, nn.ELU, nn.SELU, nn.GELU, nn.SiLU, nn.Mish,
                nn.Tanh, nn.Sigmoid, nn.Softplus, nn.Hardtanh, nn.Dropout)
_WEIGHTED = (nn.Linear, nn.Conv1d, nn.Conv2d, nn.Conv3d)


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


def _linearise(module: nn.Module, shift) -> int:
    """Make ``module`` linear in place and hook its weight layers; returns how many."""
    count = 0
    for name, child in list(module.named_children()):
        if isinstance(child, _WEIGHTED):
            child.register_forward_hook(lambda _m, _inp, out: shift(out))
            count += 1
        elif isinstance(child, nn.LSTMCell):
            setattr(module, name, _LinearLSTMCell(child, shift))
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
            own = [p for p in child.parameters(recurse=False)]
            if own:
                raise ValueError(f"audit cannot attribute the parameters of {name!r} "
                                 f"({type(child).__name__}); use Linear, Conv or LSTMCell modules")
            count += _linearise(child, shift)
    return count


def measure_paths(net: nn.Module, horizon: int | None = None, seed: int = 0,
                  inputs: str = "observation") -> dict[int, tuple[int, ...]]:
    """``{lag k: sorted numbers of weight layers on the paths from s_{t-k}}`` for the output
    at tick ``horizon``, measured on ``net`` started from zero state; with ``inputs="action"``
    the paths from the agent's own last actions ``a_{t-k}`` instead (empty for a net without
    action input).

    ``net`` must follow the minirt interface (``initial_state``, ``net(obs, state)``, an
    ``obs_shape`` or ``obs_dim``; optionally ``last_action_dim`` and ``num_last_actions``) and
    build its computation from modules. Default horizon: ``2 * num_layers + 2`` ticks.
    """
    n = getattr(net, "num_layers", 4)
    horizon = 2 * n + 2 if horizon is None else horizon
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1; got {horizon!r}")
    longest = max(MAX_HORIZON, 4 * n + 4)
    if horizon > longest:  # the measurement unrolls horizon ticks with a copy per depth: memory ~ horizon^2
        raise ValueError(f"horizon must be at most {longest} ticks for a net of {n} layers (the default is "
                         f"{2 * n + 2}); got {horizon:,}")
    if inputs not in INPUTS:
        raise ValueError(f"inputs must be one of {INPUTS}; got {inputs!r}")
    if inputs == "action" and not getattr(net, "last_action_dim", 0):
        return {}
    weighted = sum(1 for m in net.modules() if isinstance(m, _WEIGHTED + (nn.LSTMCell,)))
    cap = weighted * (horizon + 1)  # no path can cross more weight layers than this
    budget = min(cap, getattr(net, "layers_per_tick", 1) * (horizon + 1) + weighted)
    while True:
        found = _measure(net, horizon, budget, seed, inputs)
        if found is not None:
            return found
        if budget >= cap:
            raise ValueError("a path crosses more weight layers than the net has per tick; the audit "
                             "supports each weight module applied at most once per tick")
        budget = min(cap, 2 * budget)


MAX_HORIZON = 512
"""The most ticks :func:`measure_paths` unrolls (or 4 N + 4 for a net of N layers, if that is more)."""


def _measure(net, horizon, budget, seed, inputs="observation"):
    """One measurement with depth copies 0..budget+1; None if a path went deeper."""
    copies, ticks = budget + 2, horizon + 1
    model = copy.deepcopy(net).double().eval()
    overflow = []

    def shift(out: torch.Tensor) -> torch.Tensor:
        parts = out.reshape(copies, -1, *out.shape[1:])
        overflow.append(bool(parts[-1].abs().max() > 0))
        return torch.cat([torch.zeros_like(parts[:1]), parts[:-1]]).reshape(out.shape)

    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("bias"):
                p.zero_()  # biases would fill every depth copy
        _linearise(model, shift)
        # batch layout (copy, group): observation group tau receives a random observation at tick
        # tau only; action group (tau, p) a random action in slot p of the last-action input at tick tau
        obs_shape = tuple(getattr(model, "obs_shape", None) or (model.obs_dim,))
        gen = torch.Generator().manual_seed(seed)
        la_dim = getattr(model, "last_action_dim", 0)
        slots = getattr(model, "num_last_actions", 1) or 1
        width = la_dim // slots if la_dim else 0
        if inputs == "observation":
            groups = [(tau, None, horizon - tau) for tau in range(ticks)]
        else:
            # the outputs of ticks >= 1 only: the DAG's first tick is the net's tick 1 (an observation
            # given at tick 0 is read at tick 1), and the DAG counts no action before it
            groups = [(tau, p, horizon - tau + 1 + p) for tau in range(ticks) for p in range(slots) if tau - 1 - p >= 1]
        batch = copies * len(groups)
        state = model.initial_state(batch)
        out = None
        for tau in range(ticks):
            x = torch.zeros((copies, len(groups), *obs_shape), dtype=torch.float64)
            acts = torch.zeros((copies, len(groups), la_dim), dtype=torch.float64)
            for g, (source_tick, slot, _) in enumerate(groups):
                if source_tick != tau:
                    continue
                if slot is None:
                    x[0, g] = torch.rand(obs_shape, generator=gen, dtype=torch.float64) + 0.5
                else:
                    acts[0, g, slot * width:(slot + 1) * width] = torch.rand(width, generator=gen,
                                                                             dtype=torch.float64) + 0.5
            kwargs = {"last_action": acts.reshape(batch, la_dim)} if la_dim else {}
            out, state = model(x.reshape(batch, *obs_shape), state, **kwargs)
    if any(overflow):
        return None
    nonzero = out.reshape(copies, len(groups), -1).abs().amax(dim=-1) > 0  # (depth, group)
    found: dict[int, set[int]] = {}
    for d, g in nonzero.nonzero().tolist():
        found.setdefault(groups[g][2], set()).add(d)
    return {k: tuple(sorted(found[k])) for k in sorted(found)}


def observation_lags(net: nn.Module, horizon: int | None = None) -> list[int]:
    """Sorted lags k (ticks; 0 = the current observation) whose observation influences the
    output of ``net``, measured on the module itself (see :func:`measure_paths`)."""
    return list(measure_paths(net, horizon))


@dataclass
class AuditReport:
    """Result of :func:`audit`. ``ok`` is true when there are no violations or mismatches."""
    paths: dict[int, tuple[int, ...]]
    dag_paths: dict[int, tuple[int, ...]] | None
    delta: Fraction
    violations: list[tuple[int, int]] = field(default_factory=list)   # (lag, layers)
    mismatch: str = ""
    action_paths: dict[int, tuple[int, ...]] = field(default_factory=dict)   # from a_{t-k}; empty: no action input
    dag_action_paths: dict[int, tuple[int, ...]] | None = None
    action_violations: list[tuple[int, int]] = field(default_factory=list)  # (lag, layers)

    @property
    def ok(self) -> bool:
        return not self.violations and not self.action_violations and not self.mismatch

    @property
    def lags(self) -> list[int]:
        return list(self.paths)

    def summary(self) -> str:
        """One line per lag: the lag, the layers on its paths, the allowed maximum."""
        lines = []
        for name, paths in (("s", self.paths), ("a", self.action_paths)):
            for k, depths in paths.items():
                limit = allowed_layers(k, self.delta)
                flag = "" if max(depths) <= limit else "   <-- breaks L <= floor(k/δ)"
                unit = "layer" if tuple(depths) == (1,) else "layers"
                lines.append(f"{name}_(t-{k}): through {', '.join(map(str, depths))} {unit} (allowed <= {limit}){flag}")
        if self.mismatch:
            lines.append(self.mismatch)
        lines.append("audit passed" if self.ok else "audit FAILED")
        return "\n".join(lines)


def _in_env_steps(paths: dict, ticks: int) -> dict:
    """Lags measured in ticks, as env steps (``ticks`` env steps per tick)."""
    return {k * ticks: depths for k, depths in paths.items()}


def audit(net: nn.Module, horizon: int | None = None, dag: PipelineDAG | None = None,
          raise_on_failure: bool = True, delta=None) -> AuditReport:
    """Audit ``net`` against the delay constraint and against its DAG.

    Measures the paths (:func:`measure_paths`) from the observations and from the agent's last
    actions, checks ``L(s_{t-k}, a_t) <= floor(k/δ)`` and ``L(a_{t-k}, a_t) <= floor(k/δ)``, and
    compares lags and depths with ``dag`` (default: ``PipelineDAG.from_net(net, delta=delta)``;
    pass ``dag=False`` to skip). Raises :class:`minirt.DelayConstraintError` on any violation or
    difference unless ``raise_on_failure=False``.

    ``delta``: the neural execution time the net runs at, default that of ``dag`` if given, else
    1/``net.layers_per_tick``. An integer δ runs one tick per δ env steps (the env repeats each
    action), so a lag of k ticks is k δ env steps; δ = 1/m needs ``layers_per_tick = m``. Lags
    in the report are in env steps.

    ``net`` must follow the minirt interface (see :func:`measure_paths`): a plain module such as
    ``nn.Linear`` has no pipeline state to audit and is refused with a ``ValueError``.
    """
    missing = [name for name in ("initial_state",) if not callable(getattr(net, name, None))]
    if not (getattr(net, "obs_shape", None) or getattr(net, "obs_dim", None)):
        missing.append("obs_dim or obs_shape")
    if missing:
        raise ValueError(f"audit needs a pipelined module with the minirt interface (initial_state(batch), "
                         f"net(obs, state) -> (out, state), obs_dim or obs_shape); {type(net).__name__} lacks "
                         f"{', '.join(missing)}. Build it with minirt.PipelinedMLP / PipelinedCNN, or add these")
    m = getattr(net, "layers_per_tick", 1)
    if delta is None:
        delta = dag.delta if isinstance(dag, PipelineDAG) else Fraction(1, m)
    delta = as_fraction(delta)
    if isinstance(dag, PipelineDAG) and dag.delta != delta:
        raise ValueError(f"delta={delta} differs from the delta of dag ({dag.delta})")
    if delta.denominator == 1 and m == 1:
        ticks = int(delta)  # env steps per tick
    elif delta.numerator == 1 and delta.denominator == m:
        ticks = 1
    elif delta.numerator != 1 and delta.denominator != 1:
        raise ValueError(f"delta must be an integer or 1/m to audit a module; got {delta}")
    else:
        need = 1 if delta.denominator == 1 else delta.denominator
        runs = f"delta=1/{m}" if m > 1 else "an integer delta"
        raise ValueError(f"delta={delta} needs a net with layers_per_tick={need}; this one has "
                         f"layers_per_tick={m} (it runs at {runs})")
    h = 2 * getattr(net, "num_layers", 4) + 2 if horizon is None else horizon
    paths = _in_env_steps(measure_paths(net, h), ticks)
    action_paths = _in_env_steps(measure_paths(net, h, inputs="action"), ticks)

    def over(found):
        return [(k, d) for k, depths in found.items() for d in depths if d > allowed_layers(k, delta)]

    dag_paths, dag_action_paths, mismatch = None, None, ""
    if dag is not False:
        if dag is None:
            if not hasattr(net, "architecture"):
                raise ValueError("net declares no `architecture`; pass dag=PipelineDAG(...) to compare "
                                 "with, or dag=False to check the constraint only")
            dag = PipelineDAG.from_net(net, delta=delta, horizon=(h + 1) * ticks)
        dag_paths, dag_action_paths = dag.path_depths(h * ticks), dag.action_path_depths(h * ticks)
        diff = []
        for name, module_found, dag_found in (("s", paths, dag_paths), ("a", action_paths, dag_action_paths)):
            diff += [f"{name}_(t-{k}): module {module_found.get(k, ())} vs DAG {dag_found.get(k, ())}"
                     for k in sorted(set(module_found) | set(dag_found)) if module_found.get(k) != dag_found.get(k)]
        if diff:
            mismatch = f"module and {dag!r} disagree: " + "; ".join(diff)
    report = AuditReport(paths, dag_paths, delta, over(paths), mismatch, action_paths, dag_action_paths,
                         over(action_paths))
    if raise_on_failure and not report.ok:
        raise DelayConstraintError(f"audit of {type(net).__name__} failed:\n{report.summary()}")
    return report
