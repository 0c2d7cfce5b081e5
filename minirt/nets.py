"""Pipelined networks: every layer computes at once, on the previous tick's output below.

An N-layer pipelined network emits one output per tick. Layer j at tick t reads the
values that its sources *latched* at the end of tick t-1, so the output at tick t is built
from the observations of ticks t-1, ..., t-N and never from the observation of tick t.
The latches are the network's ``state``: a plain dict of tensors,

``state["obs"]``
    the observation latched at the previous tick, prepared for the first layer
    (MLP: ``(B, obs_dim)``; CNN: ``(B, C, H, W)`` in the module's dtype, or in the autocast
    dtype inside a ``torch.autocast`` region, as are all latches computed there);
``state["h1"] ... state["h{N-1}"]``
    the outputs of layers 1..N-1 latched at the previous tick;
``state["c{j}"]``
    the cell state of the LSTM stage ``j`` (only with ``lstm=True``).

With ``layers_per_tick=m`` the layers are grouped into macro layers of m consecutive
layers; inside a macro layer values flow within the tick, between macro layers through
the latches (this is how a neural execution time delta = 1/m is run).

Two interfaces, equal to 1e-6 (tested):

- ``out, state = net(obs, state)`` advances one tick;
- ``outs, state = net.unroll(obs_seq, state)`` advances T ticks at once. Each layer is
  called once on the whole time-shifted sequence of its inputs (about N batched calls for
  T ticks); only an LSTM stage loops over time.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .checks import check_positive_int
from .skips import SKIPS, check_skip, layer_sources
from fractions import Fraction

from .timing import Timing

MAX_WEIGHTS = 10**9
MAX_STATE_VALUES = 2**31  # about 8 GB of float32 latches: a batch beyond it is a typo
"""The largest network minirt builds (weights of its main path). Larger ones are refused at once
instead of allocating until memory runs out."""

__all__ = ["PipelinedMLP", "PipelinedCNN", "PipelineLayer", "PipelineLSTMLayer", "SKIPS", "greedy_table"]

State = dict[str, torch.Tensor]

# Counts the parameters and submodules registered anywhere (torch's global registration hooks): a
# stacked tick re-reads which Parameters its layers hold only when this moved, not at every tick.
_REGISTRATIONS = [0]


def _registered(*_):
    _REGISTRATIONS[0] += 1


def _any_autocast() -> bool:
    """Whether autocast is on for any device (torch's one question for all of them, where it has it;
    else the CPU's and CUDA's)."""
    return _ANY_AUTOCAST() if _ANY_AUTOCAST is not None else (
        torch.is_autocast_enabled("cpu") or torch.is_autocast_enabled("cuda"))


_ANY_AUTOCAST = getattr(torch._C, "_is_any_autocast_enabled", None)
_data_ptr = torch.Tensor.data_ptr

nn.modules.module.register_module_parameter_registration_hook(_registered)
nn.modules.module.register_module_module_registration_hook(_registered)


class PipelineLayer(nn.Module):
    """One pipeline stage: adapt each source, concatenate, apply ``op`` and activation.

    ``adapters[i]`` turns source i into the shape the op takes (identity, max-pooling,
    flattening). With ``residual=True`` the main source (the first) is added to the output.
    Inputs carry a flat leading batch dimension ``M`` (ticks times environments).
    """

    def __init__(self, adapters: Sequence[nn.Module], op: nn.Module, activation: nn.Module | None,
                 residual: bool = False):
        super().__init__()
        self.adapters = nn.ModuleList(adapters)
        self.op = op
        self.activation = activation if activation is not None else nn.Identity()
        self.residual = residual

    def forward(self, sources: Sequence[torch.Tensor], last_action: torch.Tensor | None = None) -> torch.Tensor:
        xs = [adapt(s) for adapt, s in zip(self.adapters, sources)]
        if last_action is not None:
            xs.append(last_action)
        y = self.activation(self.op(torch.cat(xs, dim=1) if len(xs) > 1 else xs[0]))
        return y + sources[0] if self.residual else y


class PipelineLSTMLayer(nn.Module):
    """An LSTM stage: one pipeline stage with its own recurrence across ticks.

    At tick t it reads its sources latched at t-1 and its own ``(h, c)`` of tick t-1.
    Its output is ``h``, which is also what the next stage latches.
    """

    def __init__(self, adapters: Sequence[nn.Module], in_features: int, hidden: int):
        super().__init__()
        self.adapters = nn.ModuleList(adapters)
        self.cell = nn.LSTMCell(in_features, hidden)

    def inputs(self, sources: Sequence[torch.Tensor], last_action: torch.Tensor | None) -> torch.Tensor:
        xs = [adapt(s) for adapt, s in zip(self.adapters, sources)]
        if last_action is not None:
            xs.append(last_action)
        return torch.cat(xs, dim=1) if len(xs) > 1 else xs[0]


def _as_tensor(obs, name: str) -> torch.Tensor:
    """``obs`` as a real tensor: numpy arrays and nested lists are converted, complex values refused."""
    if not isinstance(obs, torch.Tensor):
        try:
            obs = torch.as_tensor(obs)
        except (TypeError, ValueError, RuntimeError):
            raise TypeError(f"{name} must be a tensor (or a numpy array); got {type(obs).__name__}") from None
    if obs.is_complex():
        raise ValueError(f"{name} must be real; got dtype {obs.dtype}")
    return obs


class _PipelinedNet(nn.Module):
    """Shared machinery of :class:`PipelinedMLP` and :class:`PipelinedCNN`.

    Subclasses describe their layers (output shape and type of each) and call ``_build``.
    """

    # ------------------------------------------------------------------ construction
    def _init_common(self, skip: str, layers_per_tick: int | None, lstm: bool, last_action_dim: int,
                     num_last_actions: int = 1, timing: Timing | None = None):
        self.skip = check_skip(skip)
        if timing is not None:
            if not isinstance(timing, Timing):
                raise ValueError(f"timing must be a minirt.timing.Timing (e.g. Timing.pipelined(delta, num_layers)) "
                                 f"or None; got {timing!r}")
            if layers_per_tick is not None:
                raise ValueError(f"give layers_per_tick or timing, not both (the timing has layers_per_tick="
                                 f"{timing.layers_per_tick}); got layers_per_tick={layers_per_tick!r}")
            layers_per_tick = timing.layers_per_tick
        self.layers_per_tick = check_positive_int("layers_per_tick", 1 if layers_per_tick is None else layers_per_tick)
        self._given_timing = timing
        self.last_action_dim = check_positive_int("last_action_dim", last_action_dim, minimum=0)
        self.num_last_actions = check_positive_int("num_last_actions", num_last_actions)
        if self.last_action_dim % self.num_last_actions:
            raise ValueError(f"last_action_dim ({last_action_dim}) must be a multiple of num_last_actions "
                             f"({num_last_actions}): the input holds num_last_actions actions of equal width")
        if not self.last_action_dim:
            self.num_last_actions = 0
        if not isinstance(lstm, bool):
            raise ValueError(f"lstm must be True or False; got {lstm!r}")
        self.lstm = lstm

    def _build(self, shapes: list[tuple[int, ...]], layer_types: list[str], make_op, pool_size=None):
        """Create the layers.

        shapes[0] is the prepared observation's shape, shapes[j] the output of layer j;
        layer_types[j-1] in {"conv", "fc", "lstm"}; ``make_op(j, in_channels_or_features)`` returns
        the conv or linear op of layer j; ``pool_size`` is the last conv's spatial size.
        """
        n = len(layer_types)
        self.num_layers = n
        given = self._given_timing
        if given is not None and given.num_layers != n:
            raise ValueError(f"timing is for {given.num_layers} layers; this net has {n}")
        self._timing = given or Timing(Fraction(1, self.layers_per_tick), n, self.layers_per_tick)
        del self._given_timing
        self.shapes = tuple(shapes)
        self.sources = layer_sources(n, self.skip)
        self.stage_of = self.timing.stage_of
        self.recurrent_layers = tuple(j for j in range(1, n + 1) if layer_types[j - 1] == "lstm")
        residual = []
        layers = []
        for j in range(1, n + 1):
            layer_type = layer_types[j - 1]
            adapters, width = [], 0
            for i in self.sources[j - 1]:
                src = shapes[i]
                if layer_type == "conv":
                    target = shapes[self.sources[j - 1][0]][1:]
                    adapters.append(_pool_to(src[1:], target))
                    width += src[0]
                elif len(src) == 3:
                    adapters.append(nn.Sequential(_pool_to(src[1:], pool_size), nn.Flatten()))
                    width += src[0] * pool_size[0] * pool_size[1]
                else:
                    adapters.append(nn.Identity())
                    width += src[0]
            if layer_type != "conv":
                width += self.last_action_dim
            if layer_type == "lstm":
                layers.append(PipelineLSTMLayer(adapters, width, shapes[j][0]))
                continue
            res = (self.skip == "proj-to-action-res" and j < n and shapes[j] == shapes[j - 1])
            if res:
                residual.append(j)
            act = nn.ReLU() if j < n else None
            layers.append(PipelineLayer(adapters, make_op(j, width), act, residual=res))
        self.layers = nn.ModuleList(layers)
        self.residual_layers = tuple(residual)
        self._fc_layers = tuple(j for j in range(1, n + 1) if layer_types[j - 1] != "conv")
        self._latch_keys = ("obs",) + tuple(f"h{j}" for j in range(1, n))  # the latches, by the layer that writes
        # whether _stacked_tick can run the net: fully connected layers only, one layer per tick (every
        # layer reads the latches of the previous tick), no recurrent stage
        self._stackable = self.layers_per_tick == 1 and not self.recurrent_layers and len(self._fc_layers) == n
        self.action_layers = self._fc_layers if self.last_action_dim else ()

    @property
    def timing(self) -> Timing:
        """How the net runs in time (:class:`minirt.timing.Timing`, read-only): the one it was built with,
        else ``layers_per_tick`` layers a tick at δ = 1/``layers_per_tick``."""
        return self._timing

    @property
    def num_stages(self) -> int:
        """The pipeline's stages, ceil(num_layers / layers_per_tick), which is the number of ticks an
        observation takes to reach the output (:attr:`minirt.timing.Timing.stages`)."""
        return self.timing.stages

    @property
    def architecture(self) -> dict:
        """The declared wiring, enough to build the matching :class:`minirt.PipelineDAG`."""
        return dict(num_layers=self.num_layers, skip=self.skip, layers_per_tick=self.layers_per_tick,
                    residual_layers=self.residual_layers, recurrent_layers=self.recurrent_layers,
                    action_layers=self.action_layers, num_last_actions=self.num_last_actions)

    @torch.no_grad()
    def zero_source(self, layer: int, source: int) -> None:
        """Cut one connection, in place: zero the weights by which layer ``layer`` (1..N) reads
        ``source`` (0: the observation, j: layer j's output; one of ``self.sources[layer - 1]``). The
        paper's figure 5 removes the connections of a trained skip-connected actor this way. Only fully
        connected layers whose sources are vectors (an MLP's) are supported.

        >>> net = PipelinedMLP(4, 2, hidden=8, num_layers=3,
        ...                    skip="proj-to-action")
        >>> net.sources[2]          # layer 3 reads layer 2, the observation, layer 1
        (2, 0, 1)
        >>> net.zero_source(3, 0)   # ...and now no longer the observation
        >>> bool(net.layers[2].op.weight[:, 8:12].abs().sum() == 0)
        True
        """
        if not isinstance(layer, int) or not 1 <= layer <= self.num_layers:
            raise ValueError(f"layer must be an integer from 1 to {self.num_layers}; got {layer!r}")
        reads = self.sources[layer - 1]
        if source not in reads:
            raise ValueError(f"source must be one that layer {layer} reads, one of {reads}; got {source!r}")
        op = getattr(self.layers[layer - 1], "op", None)
        if not isinstance(op, nn.Linear) or any(len(self.shapes[i]) != 1 for i in reads):
            raise ValueError(f"zero_source supports fully connected layers with vector sources; layer {layer} "
                             f"is {type(self.layers[layer - 1]).__name__} reading shapes "
                             f"{[self.shapes[i] for i in reads]}")
        start = sum(self.shapes[i][0] for i in reads[:reads.index(source)])
        op.weight[:, start:start + self.shapes[source][0]] = 0

    # ------------------------------------------------------------------ state
    def _first_weight(self) -> torch.Tensor:
        """The first layer's weight (plain dict reads: a tick asks for its dtype and device)."""
        try:
            return self._modules["layers"]._modules["0"]._modules["op"]._parameters["weight"]
        except (KeyError, AttributeError):  # an LSTM first layer, or a net changed by hand
            return next(self.parameters())

    def _dtype(self) -> torch.dtype:
        return self._first_weight().dtype

    def _compute_dtype(self, device: torch.device) -> torch.dtype:
        """The dtype activations flow in: the module's, or autocast's lower one inside an autocast region.

        Inside ``torch.autocast`` every conv and linear layer casts its input to the autocast dtype
        anyway; preparing the observation (and the latches, masks) in that dtype too keeps the
        concatenations, masks and residual additions between the layers from being promoted to
        float32, which would cost memory passes without changing what the layers compute.
        """
        dt = self._dtype()
        if dt == torch.float32 and torch.is_autocast_enabled(device.type):
            return torch.get_autocast_dtype(device.type)
        return dt

    def _device(self) -> torch.device:
        return self._first_weight().device

    def state_keys(self) -> list[str]:
        """Names of the tensors in ``state``, in order."""
        keys = ["obs"] + [f"h{j}" for j in range(1, self.num_layers)]
        return keys + [f"c{j}" for j in self.recurrent_layers]

    def _key(self, i: int) -> str:
        return "obs" if i == 0 else f"h{i}"

    def initial_state(self, batch_size: int, obs: torch.Tensor | None = None) -> State:
        """A fresh state for ``batch_size`` environments.

        Without ``obs``: all latches zero (the paper's SAC). With ``obs`` (shape
        ``(batch_size, *obs_shape)``): the latches hold one instantaneous forward pass on it,
        as if it had been observed forever (the paper's PPO), so the first output equals
        ``net.instantaneous(obs)`` for feed-forward nets.
        """
        check_positive_int("batch_size", batch_size)
        values = batch_size * sum(math.prod(shape) for shape in self.shapes[:self.num_layers])
        if values > MAX_STATE_VALUES:
            raise ValueError(f"batch_size={batch_size:,} would need {values:,} state values; at most "
                             f"{MAX_STATE_VALUES:,} are allowed (a smaller batch)")
        dt, dev = self._dtype(), self._device()
        state = {self._key(i): torch.zeros((batch_size, *self.shapes[i]), dtype=dt, device=dev)
                 for i in range(self.num_layers)}
        for j in self.recurrent_layers:
            state[f"c{j}"] = torch.zeros((batch_size, *self.shapes[j]), dtype=dt, device=dev)
        if obs is None:
            return state
        x = self._prepare(_as_tensor(obs, "obs"), batch_dims=1)
        if x.shape[0] != batch_size:
            raise ValueError(f"obs must have batch size {batch_size}; got shape {tuple(obs.shape)}")
        values, cells = self._instant_pass(x, keep_output=False)
        state.update({self._key(i): values[i] for i in range(self.num_layers)})
        state.update({f"c{j}": c for j, c in cells.items()})
        return state

    def reset_state(self, state: State, mask: torch.Tensor) -> State:
        """Zero the state of the environments where ``mask`` (shape ``(B,)``, bool) is true."""
        sizes = {v.shape[0] for v in state.values()} if isinstance(state, dict) else set()
        keep = ~_as_bool_mask(mask, "mask", batch_size=sizes.pop() if len(sizes) == 1 else None)
        return {k: v * keep.to(v.dtype).view(-1, *([1] * (v.dim() - 1))) for k, v in state.items()}

    # ------------------------------------------------------------------ computation
    def _check_obs(self, obs: torch.Tensor, batch_dims: int) -> None:
        """Raise ``ValueError`` unless ``obs`` has ``batch_dims`` leading axes and the net's observation shape."""
        raise NotImplementedError

    def _prepare(self, obs: torch.Tensor, batch_dims: int) -> torch.Tensor:
        """Check the observation's shape and convert it for the first layer."""
        raise NotImplementedError

    def _instant_pass(self, x: torch.Tensor, keep_output: bool = True):
        """All layers in one go on the same observation (an ordinary forward pass)."""
        values = {0: x}
        cells = {}
        zero_action = (x.new_zeros((x.shape[0], self.last_action_dim)) if self.last_action_dim else None)
        for j in range(1, self.num_layers + 1):
            layer = self.layers[j - 1]
            srcs = [values[i] for i in self.sources[j - 1]]
            act = zero_action if j in self._fc_layers else None
            if j in self.recurrent_layers:
                h0 = x.new_zeros((x.shape[0], *self.shapes[j]))
                values[j], cells[j] = layer.cell(layer.inputs(srcs, act), (h0, h0))
            else:
                values[j] = layer(srcs, act)
        if not keep_output:
            del values[self.num_layers]
        return values, cells

    def instantaneous(self, obs: torch.Tensor) -> torch.Tensor:
        """The ordinary, undelayed forward pass: all N layers on ``obs`` (shape ``(B, *obs_shape)``).

        Recurrent stages start from zero; the last action, if any, is zero.
        """
        values, _ = self._instant_pass(self._prepare(_as_tensor(obs, "obs"), batch_dims=1))
        return values[self.num_layers]

    def forward(self, obs: torch.Tensor, state: State, reset: torch.Tensor | None = None,
                last_action: torch.Tensor | None = None):
        """Advance one tick.

        Args:
            obs: ``(B, *obs_shape)``, the observation of this tick (latched, read next tick).
            state: the dict from :meth:`initial_state` or the previous call.
            reset: optional ``(B,)`` bool; true where this ``obs`` starts a new episode, so the
                state of that environment is zeroed before the tick.
            last_action: ``(B, last_action_dim)``, the actions taken at the previous
                ``num_last_actions`` ticks, most recent first (each e.g. one-hot), required when
                ``last_action_dim > 0``. They are read in this tick, undelayed: the action of
                tick t-1 was the output of tick t-1, so it is as old as a latched value.

        Returns:
            ``(out, state)`` with ``out`` of shape ``(B, out_dim)``.
        """
        ticked = self._last_ticked(state)
        if (ticked is not None and reset is None and type(obs) is torch.Tensor
                and self.fast_tick and not torch.is_grad_enabled() and obs.shape == ticked[3]
                and obs.dtype == ticked[2][1] == self._dtype() and obs.device == ticked[2][2]
                and not _any_autocast()):
            # the state the last stacked tick returned, unchanged, and an observation like that tick's:
            # nothing to check again (see _state_ready). Autocast on any device sends the tick the checked
            # way, which asks about this one (the one question costs about a fifth of the other).
            return self._stacked_tick(obs, state, None, self._last_action(last_action, obs, None))
        obs = _as_tensor(obs, "obs")
        if self._fast(obs):
            x = self._prepare(obs, batch_dims=1)
            if self._state_ready(state, x):
                keep = None if reset is None else self._keep(_as_bool_mask(reset, "reset", batch_size=x.shape[0]), x)
                return self._stacked_tick(x, state, keep, self._last_action(last_action, x, keep))
        self._check_obs(obs, 1)  # before the time axis is added, so that an error names the shape given
        if reset is not None:
            reset = _as_bool_mask(reset, "reset", batch_size=obs.shape[0])
        outs, state = self.unroll(obs.unsqueeze(0), state,
                                  resets=None if reset is None else reset.unsqueeze(0),
                                  last_actions=None if last_action is None else last_action.unsqueeze(0))
        return outs[0], state

    def unroll(self, obs_seq: torch.Tensor, state: State, resets: torch.Tensor | None = None,
               last_actions: torch.Tensor | None = None):
        """Advance T ticks; equal to T calls of ``forward``.

        Args:
            obs_seq: ``(T, B, *obs_shape)``.
            state: as in :meth:`forward`.
            resets: optional ``(T, B)`` bool, true where ``obs_seq[t]`` starts a new episode.
            last_actions: ``(T, B, last_action_dim)``, required when ``last_action_dim > 0``.

        Returns:
            ``(outs, state)`` with ``outs`` of shape ``(T, B, out_dim)``.
        """
        fast = isinstance(obs_seq, torch.Tensor) and obs_seq.dim() > 0 and obs_seq.shape[0] == 1 and self._fast(obs_seq)
        x, keep, acts, stacked = self._check_inputs(obs_seq, state, resets, last_actions, fast=fast)
        if stacked:
            out, new_state = self._stacked_tick(x[0], state, None if keep is None else keep[0],
                                                None if acts is None else acts[0])
            return out.unsqueeze(0), new_state
        T = x.shape[0]
        seqs, new_cells = self._run(x, state, keep, acts, {j: (0, T) for j in range(1, self.num_layers + 1)})
        new_state = {self._key(i): seqs[i][-1] for i in range(self.num_layers)}
        new_state.update({f"c{j}": c for j, c in new_cells.items()})
        return seqs[self.num_layers], new_state

    def last_output(self, obs_seq: torch.Tensor, state: State, resets: torch.Tensor | None = None,
                    last_actions: torch.Tensor | None = None) -> torch.Tensor:
        """``unroll(...)[0][-1]``, the output at the last tick only, computing only what it needs.

        Layer j is evaluated only at the ticks whose values reach the last output (for a
        vanilla N-layer net: one tick per layer instead of T), which is what SAC's actor and
        target need from a replayed sub-trajectory. Same arguments as :meth:`unroll`;
        returns ``(B, out_dim)``.
        """
        x, keep, acts, _ = self._check_inputs(obs_seq, state, resets, last_actions)
        T, n = x.shape[0], self.num_layers
        windows = {n: (T - 1, T)}  # layer -> [lo, hi): the ticks it is evaluated at
        for i in range(n - 1, 0, -1):
            lo, hi = T, 0
            for j in range(i + 1, n + 1):
                if i not in self.sources[j - 1]:
                    continue
                shift = 0 if self.stage_of[i] == self.stage_of[j] else 1
                lo, hi = min(lo, windows[j][0] - shift), max(hi, windows[j][1] - shift)
            if i in self.recurrent_layers:
                lo = 0  # a recurrent stage carries its cell through every tick
            lo = min(max(lo, 0), T - 1)
            windows[i] = (lo, max(hi, lo + 1))
        seqs, _ = self._run(x, state, keep, acts, windows)
        return seqs[n][-1]

    def _check_state(self, state, batch: int) -> None:
        """Raise ``ValueError`` unless ``state`` holds exactly this net's latches, each of shape
        ``(batch, *shape)`` (a state of another net, or of another batch size, is refused)."""
        if not isinstance(state, dict):
            raise ValueError(f"state must be the dict that net.initial_state(batch_size) makes; got "
                             f"{type(state).__name__}")
        keys = self.state_keys()
        missing, extra = set(keys) - set(state), set(state) - set(keys)
        if missing or extra:
            raise ValueError(f"state has latches {sorted(state)}, this net has {keys} (a state of another net?); "
                             "make it with net.initial_state(batch_size)")
        for key in keys:
            i = 0 if key == "obs" else int(key[1:])
            want = (batch, *self.shapes[i])
            if not isinstance(state[key], torch.Tensor) or tuple(state[key].shape) != want:
                got = tuple(state[key].shape) if isinstance(state[key], torch.Tensor) else type(state[key]).__name__
                raise ValueError(f"state[{key!r}] has shape {got}; this net's {key} is {want} for batch size {batch}")

    def _fast(self, obs: torch.Tensor) -> bool:
        """Whether a tick on ``obs`` may run :meth:`_stacked_tick`: :attr:`fast_tick`, a net it can run
        (:attr:`_stackable`), no gradients and no autocast (as the agents act)."""
        return (self.fast_tick and self._stackable and not torch.is_grad_enabled()
                and not torch.is_autocast_enabled(obs.device.type))

    def _state_ready(self, state, x: torch.Tensor) -> bool:
        """Check ``state`` for a tick on ``x (B, ...)``, prepared (a ``ValueError`` where it is not this
        net's, :meth:`_check_state`), and say whether :meth:`_stacked_tick` can read it: its latches in
        ``x``'s dtype and on its device. The state the last stacked tick of this net returned, the same
        dict holding the same tensors, is not checked again."""
        ticked = self._last_ticked(state)
        if ticked is not None and ticked[2] == (x.shape[0], x.dtype, x.device):
            return True
        self._check_state(state, x.shape[0])
        return all(v.dtype == x.dtype and v.device == x.device for v in state.values())

    def _last_ticked(self, state):
        """What the last stacked tick recorded (``(state, its tensors, (B, dtype, device), x.shape)``) where
        ``state`` is the state it returned, the same dict holding the same tensors; else None."""
        ticked = self.__dict__.get("_ticked")
        if (ticked is not None and ticked[0] is state and len(state) == len(ticked[1])
                and all(v is w for v, w in zip(state.values(), ticked[1]))):
            return ticked
        return None

    @staticmethod
    def _keep(reset: torch.Tensor, x: torch.Tensor) -> torch.Tensor | None:
        """``(B,)`` (or ``(T, B)``) 0 where ``reset`` (bool) starts an episode, else 1, in ``x``'s dtype; None where nothing
        is reset (checked on CPU only, where reading the flag does not wait for a device)."""
        if reset.device.type == "cpu" and not bool(reset.any()):
            return None
        return (~reset).to(x.dtype)

    def _last_action(self, last_action, x: torch.Tensor, keep: torch.Tensor | None) -> torch.Tensor | None:
        """:meth:`forward`'s ``last_action`` checked against the net, in ``x``'s dtype, zeroed at resets."""
        if not self.last_action_dim:
            if last_action is not None:
                raise ValueError("last_action given, but the net was built with last_action_dim=0")
            return None
        want = (x.shape[0], self.last_action_dim)
        if not isinstance(last_action, torch.Tensor) or tuple(last_action.shape) != want:
            got = tuple(last_action.shape) if isinstance(last_action, torch.Tensor) else last_action
            raise ValueError(f"last_action must have shape (B, last_action_dim) = {want}; got {got}")
        act = last_action.to(x.dtype)
        return act if keep is None else act * keep.unsqueeze(-1)

    def _check_inputs(self, obs_seq, state, resets, last_actions, fast: bool = False):
        """Validate :meth:`unroll`'s arguments; return ``x (T, B, ...)``, ``keep (T, B)`` or None,
        the last actions ``(T, B, A)`` (zeroed at resets) or None, and whether the stacked tick may run
        (``fast``, and the state's latches in the dtype and on the device it computes in). With ``fast``,
        the state the last stacked tick returned, unchanged, is not checked again (:meth:`_state_ready`)."""
        x = self._prepare(_as_tensor(obs_seq, "obs_seq"), batch_dims=2)
        T, B = x.shape[:2]
        if T == 0:
            raise ValueError("obs_seq must hold at least one tick (T >= 1); got shape "
                             f"{tuple(obs_seq.shape)}")
        stacked = fast and self._state_ready(state, x[0])
        if not fast:
            self._check_state(state, B)
        keep = None
        if resets is not None:
            resets = _as_bool_mask(resets, "resets", dims=2)
            if tuple(resets.shape) != (T, B):
                raise ValueError(f"resets must have shape (T, B) = {(T, B)}; got {tuple(resets.shape)}")
            keep = self._keep(resets, x)  # None where nothing is reset: multiplying by 1 changes nothing
        acts = None
        if self.last_action_dim:
            if last_actions is None or tuple(last_actions.shape) != (T, B, self.last_action_dim):
                got = None if last_actions is None else tuple(last_actions.shape)
                raise ValueError(f"last_actions must have shape (T, B, last_action_dim) = "
                                 f"{(T, B, self.last_action_dim)}; got {got}")
            acts = last_actions.to(x.dtype)
            if keep is not None:
                acts = acts * keep.unsqueeze(-1)
        elif last_actions is not None:
            raise ValueError("last_actions given, but the net was built with last_action_dim=0")
        return x, keep, acts, stacked

    def _run(self, x, state, keep, acts, windows):
        """Evaluate layer j at the ticks ``windows[j] = (lo, hi)``; ``x`` is ``(T, B, ...)``.

        ``seqs[j]`` holds layer j's values at ticks lo..hi-1. A window must contain every tick
        its readers need (the previous tick for a latched read, the same tick within a macro
        layer); :meth:`unroll` uses ``(0, T)`` everywhere.
        """
        T, B = x.shape[:2]
        seqs, new_cells = {0: x}, {}
        windows = {0: (0, T), **windows}
        for j in range(1, self.num_layers + 1):
            layer = self.layers[j - 1]
            lo, hi = windows[j]
            srcs = []
            for i in self.sources[j - 1]:
                src_lo = windows[i][0]
                if i > 0 and self.stage_of[i] == self.stage_of[j]:
                    srcs.append(seqs[i][lo - src_lo:hi - src_lo])  # same macro layer: this tick's value
                else:
                    srcs.append(_latched(seqs[i], state[self._key(i)], None if keep is None else keep[lo:hi],
                                         lo - src_lo, hi - lo))
            act = acts[lo:hi].flatten(0, 1) if acts is not None and j in self._fc_layers else None
            if j in self.recurrent_layers:
                seqs[j], new_cells[j] = self._unroll_lstm(layer, srcs, act, state[f"h{j}"], state[f"c{j}"],
                                                          None if keep is None else keep[lo:hi])
            else:
                out = layer([s.flatten(0, 1) for s in srcs], act)
                seqs[j] = out.unflatten(0, (hi - lo, B))
        return seqs, new_cells

    @staticmethod
    def _unroll_lstm(layer, srcs, act, h, c, keep):
        """``nn.LSTMCell``'s equations over T ticks, with the input's projection for all ticks in one
        product: the input weights (4 hidden x in_features, e.g. 2048 x 6400 after a conv stage)
        are read once instead of once a tick. Outputs, states and gradients are ``LSTMCell``'s to
        rounding (a product over T x B rows may round otherwise than T products over B), in the
        same dtype, inside ``torch.autocast`` too. Another cell module in its place (the
        dependence audit's linearised one) is called tick by tick."""
        T, B = srcs[0].shape[:2]
        cell = layer.cell
        batched = isinstance(cell, nn.LSTMCell)
        inputs = layer.inputs([s.flatten(0, 1) for s in srcs], act)
        if batched:
            gates_in = F.linear(inputs, cell.weight_ih, cell.bias_ih).unflatten(0, (T, B))
        else:
            inputs = inputs.unflatten(0, (T, B))
        hs = []
        for t in range(T):
            if keep is not None:
                h, c = h * keep[t].unsqueeze(-1), c * keep[t].unsqueeze(-1)
            if batched:
                i, f, g, o = (gates_in[t] + F.linear(h, cell.weight_hh, cell.bias_hh)).chunk(4, dim=1)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = torch.sigmoid(o) * torch.tanh(c)
            else:
                h, c = cell(inputs[t], (h, c))
            hs.append(h)
        return torch.stack(hs), c

    # ------------------------------------------------------------------ the stacked tick
    fast_tick = True
    """Whether a single tick without gradients (:meth:`forward`, or :meth:`unroll` of one tick, under
    ``torch.no_grad()`` and outside autocast: how the agents act) runs :meth:`_stacked_tick`, where the net
    has one (:attr:`_stackable`). False: every tick runs the per-layer reference path :meth:`_run`, which
    computes the same numbers (tested equal). The dependence audit counts layers on the reference path
    and checks that the two agree."""

    def _stack_groups(self) -> list[tuple]:
        """The groups of :meth:`_stacked_tick`: the layers that read sources of the same widths and write the
        same width, each group's weights kept in one tensor ``(K, out, in)`` (and its biases in one ``(K,
        out)``), which the layers' own ``Linear`` weights are views of, so that an optimizer's step, a
        loaded state dict or a cut connection changes both. Where a weight is no longer such a view (the
        net was moved to another dtype or device, or a weight replaced), the group is stacked again from
        the layers' current weights, which become views of the new stack. Each group: ``(layers,
        weights.transpose(1, 2), biases (K, 1, out), parts, relu, residual)``, where ``parts`` says how to
        build its input ``(K, B, in)`` (``(True, i)``: latch i, the same for every layer, e.g. the
        observation; ``(False, (i, ...))``: one latch per layer, stacked), ``relu`` how many of its layers
        (the first) have one, and ``residual`` the ``(k, j)`` whose main source is added."""
        plan = getattr(self, "_plan", None)
        if plan is None:
            by_shape: dict = {}
            for j in range(1, self.num_layers + 1):
                sig = (tuple(self.shapes[i][0] for i in self.sources[j - 1]), self.shapes[j][0])
                by_shape.setdefault(sig, []).append(j)
            plan = self._plan = []
            for layers in by_shape.values():
                layers = tuple(layers)
                parts = []
                for p in range(len(self.sources[layers[0] - 1])):
                    read = tuple(self.sources[j - 1][p] for j in layers)
                    parts.append((True, read[0]) if len(set(read)) == 1 else (False, read))
                static = (tuple(parts), sum(j < self.num_layers for j in layers),
                          tuple((k, j) for k, j in enumerate(layers) if j in self.residual_layers))
                # [its layers' keys in self.layers, its layers, the static part, the group, its weights'
                # addresses, the Parameters]
                plan.append([tuple(str(j - 1) for j in layers), layers, static, None, (), ()])
        stamp = _REGISTRATIONS[0]
        if getattr(self, "_plan_stamp", None) != stamp:  # a Parameter or a layer may have been replaced
            layer_modules = self._modules["layers"]._modules
            for entry in plan:
                params = []
                for key in entry[0]:
                    held = layer_modules[key]._modules["op"]._parameters
                    params += (held["weight"], held["bias"])
                entry[5] = tuple(params)
            self._plan_stamp = stamp
        for entry in plan:
            keys, layers, static, group, pointers, params = entry
            if group is not None and tuple(map(_data_ptr, params)) == pointers:
                continue
            with torch.no_grad():
                weights, biases = torch.stack(params[0::2]), torch.stack(params[1::2])
                for k in range(len(layers)):  # the Parameters stay (an optimizer holds them); their data moves
                    params[2 * k].data, params[2 * k + 1].data = weights[k], biases[k]
            entry[3] = (layers, weights.transpose(1, 2), biases.unsqueeze(1), *static)
            entry[4] = tuple(map(_data_ptr, params))
        return [entry[3] for entry in plan]

    def _stacked_tick(self, x: torch.Tensor, state: State, keep: torch.Tensor | None,
                      act: torch.Tensor | None):
        """One tick with each group of :meth:`_stack_groups` in one batched product (``torch.baddbmm`` on
        the stacked weights): ``x (B, obs_dim)`` prepared, ``state`` checked, ``keep (B,)`` or None,
        ``act (B, A)`` (zeroed at resets) or None. The same numbers as :meth:`_run` over one tick: each
        layer reads its sources latched at the previous tick (zero where ``keep`` is 0) and the last
        actions, concatenated in the order of its weight's columns, then ReLU (not on the output) and the
        residual. Returns ``(out (B, out_dim), state)``."""
        latches = [state[key] for key in self._latch_keys]
        if keep is not None:
            keep = keep.unsqueeze(-1)
            latches = [v * keep for v in latches]
        out = [x] + [None] * self.num_layers  # the observation of this tick, latched for the next
        for layers, weights_t, biases, parts, relu, residual in self._stack_groups():
            K = len(layers)
            inputs = [latches[read].expand(K, *latches[read].shape) if shared else
                      torch.stack([latches[i] for i in read]) for shared, read in parts]
            if act is not None:
                inputs.append(act.expand(K, *act.shape))
            y = torch.baddbmm(biases, torch.cat(inputs, dim=2) if len(inputs) > 1 else inputs[0], weights_t)
            if relu:
                (y[:relu] if relu < K else y).relu_()
            for j, value in zip(layers, y.unbind(0)):
                out[j] = value
            for _, j in residual:
                out[j] = out[j] + latches[j - 1]
        new_state = dict(zip(self._latch_keys, out))
        # see _state_ready and forward: the state returned, its tensors, and the tick's batch, dtype,
        # device and observation shape
        self.__dict__["_ticked"] = (new_state, tuple(out[:-1]), (x.shape[0], x.dtype, x.device), x.shape)
        return out[-1], new_state

    def extra_repr(self) -> str:
        return (f"num_layers={self.num_layers}, skip={self.skip!r}, layers_per_tick={self.layers_per_tick}, "
                f"residual_layers={self.residual_layers}, recurrent_layers={self.recurrent_layers}, "
                f"last_action_dim={self.last_action_dim}, num_last_actions={self.num_last_actions}")


class PipelinedMLP(_PipelinedNet):
    """A pipelined multilayer perceptron (the paper's SAC actor: 3 layers of 256, ReLU).

    Args:
        obs_dim: size of the (flat) observation.
        out_dim: size of the output (e.g. mean and log-std of a Gaussian: 2 x action size).
        hidden: width of every hidden layer.
        num_layers: N, the number of weight layers (= pipeline stages at ``layers_per_tick=1``).
        skip: one of :data:`minirt.skips.SKIPS`.
        lstm: replace layer N-1 (the second-last) by an LSTM stage.
        last_action_dim: if > 0, every layer also reads the last actions, undelayed (see
            ``forward``): ``num_last_actions`` actions of ``last_action_dim // num_last_actions``.
        num_last_actions: K, how many past actions the last-action input holds.
        layers_per_tick: m, layers grouped into one macro layer per tick (delta = 1/m); default 1.
        timing: the :class:`minirt.timing.Timing` the net runs at, instead of ``layers_per_tick`` (its
            ``num_layers`` must be the net's; its ``layers_per_tick`` is used); default: m layers per
            tick at δ = 1/m.

    Shapes: ``obs`` ``(B, obs_dim)``; output ``(B, out_dim)``.
    """

    def __init__(self, obs_dim: int, out_dim: int, hidden: int = 256, num_layers: int = 3,
                 skip: str = "none", lstm: bool = False, last_action_dim: int = 0,
                 layers_per_tick: int | None = None, num_last_actions: int = 1, timing: Timing | None = None):
        super().__init__()
        self.obs_dim = check_positive_int("obs_dim", obs_dim)
        self.out_dim = check_positive_int("out_dim", out_dim)
        check_positive_int("hidden", hidden)
        check_positive_int("num_layers", num_layers)
        self._init_common(skip, layers_per_tick, lstm, last_action_dim, num_last_actions, timing)
        if lstm and num_layers < 2:
            raise ValueError(f"lstm=True needs num_layers >= 2 (the LSTM replaces layer N-1); got {num_layers}")
        weights = (num_layers - 1) * hidden * hidden + obs_dim * hidden + hidden * out_dim  # without skips
        if weights > MAX_WEIGHTS:
            raise ValueError(f"num_layers={num_layers} x hidden={hidden} needs about {weights:.2g} weights, more than "
                             f"minirt builds ({MAX_WEIGHTS:.0e}, 4 GB in float32)")
        shapes = [(obs_dim,)] + [(hidden,)] * (num_layers - 1) + [(out_dim,)]
        layer_types = ["fc"] * num_layers
        if lstm:
            layer_types[num_layers - 2] = "lstm"
        self._build(shapes, layer_types, lambda j, width: nn.Linear(width, shapes[j][0]))

    def _check_obs(self, obs, batch_dims):
        if obs.dim() != batch_dims + 1 or obs.shape[-1] != self.obs_dim:
            lead = "(B, obs_dim)" if batch_dims == 1 else "(T, B, obs_dim)"
            raise ValueError(f"obs must have shape {lead} with obs_dim={self.obs_dim}; got {tuple(obs.shape)}")

    def _prepare(self, obs, batch_dims):
        self._check_obs(obs, batch_dims)
        dtype = self._compute_dtype(obs.device)
        return obs if obs.dtype == dtype else obs.to(dtype)


class PipelinedCNN(_PipelinedNet):
    """A pipelined CNN (the paper's PPO actor): conv layers, then two fully connected layers.

    Default: 3 conv layers (kernel 3, 32/64/64 channels, stride 1, same padding: MinAtar's
    10x10 keeps its resolution), a fully connected layer of 512 and the output layer:
    N = 5 layers. For MiniGrid's 56x56x3 view use ``strides=(4, 2, 1)`` (56 -> 14 -> 7 -> 7).
    Skip sources of a different spatial size are max-pooled: to the reading conv layer's
    input size, and to the last conv layer's size before being flattened for the fully
    connected layers (paper appendix E).

    Args:
        obs_shape: ``(H, W, C)``, channels last, as the environments give it.
        out_dim: number of outputs (e.g. action logits).
        skip: one of :data:`minirt.skips.SKIPS`. Residuals (``proj-to-action-res``) are identity and sit
            on the layers whose input and output shapes agree (conv 3 by default).
        channels, strides, kernel_size: the conv layers.
        hidden: width of the fully connected layer.
        lstm: replace that fully connected layer (layer N-1) by an LSTM stage.
        last_action_dim: if > 0, the fully connected layers also read the last actions,
            undelayed (see ``forward``).
        num_last_actions: K, how many past actions the last-action input holds.
        layers_per_tick: m, layers grouped into one macro layer per tick (delta = 1/m); default 1.
        timing: the :class:`minirt.timing.Timing` the net runs at, as for :class:`PipelinedMLP` (its
            ``num_layers`` must be ``len(channels) + 2``, :meth:`minirt.PipelinedCNN.depth`).
        input_scale: multiplies the observation; ``None`` means 1/255 for uint8 and 1 otherwise.

    Shapes: ``obs`` ``(B, H, W, C)`` of bool, uint8 or float; output ``(B, out_dim)``.
    Computation happens in the module's dtype (``net.double()`` works).
    """

    def __init__(self, obs_shape: Sequence[int], out_dim: int, skip: str = "none",
                 channels: Sequence[int] = (32, 64, 64), strides: Sequence[int] = (1, 1, 1),
                 kernel_size: int = 3, hidden: int = 512, lstm: bool = False,
                 last_action_dim: int = 0, layers_per_tick: int | None = None, input_scale: float | None = None,
                 num_last_actions: int = 1, timing: Timing | None = None):
        super().__init__()
        obs_shape = tuple(obs_shape)
        if len(obs_shape) != 3 or any(not isinstance(s, int) or s < 1 for s in obs_shape):
            raise ValueError(f"obs_shape must be (H, W, C) of positive ints; got {obs_shape!r}")
        channels, strides = tuple(channels), tuple(strides)
        if not channels or len(strides) != len(channels):
            raise ValueError(f"channels and strides must be non-empty and of equal length; "
                             f"got channels={channels}, strides={strides}")
        for name, seq in (("channels", channels), ("strides", strides)):
            for v in seq:
                check_positive_int(name, v)
        check_positive_int("kernel_size", kernel_size)
        check_positive_int("hidden", hidden)
        self.obs_shape = obs_shape
        self.out_dim = check_positive_int("out_dim", out_dim)
        self.input_scale = input_scale
        self._init_common(skip, layers_per_tick, lstm, last_action_dim, num_last_actions, timing)
        h, w, c = obs_shape
        shapes = [(c, h, w)]
        pad = kernel_size // 2
        for ch, st in zip(channels, strides):
            h, w = (h + 2 * pad - kernel_size) // st + 1, (w + 2 * pad - kernel_size) // st + 1
            if h < 1 or w < 1:
                raise ValueError(f"obs_shape {obs_shape} is too small for strides {strides}")
            shapes.append((ch, h, w))
        shapes += [(hidden,), (out_dim,)]
        n_conv = len(channels)
        layer_types = ["conv"] * n_conv + ["lstm" if lstm else "fc", "fc"]  # depth(channels) of them

        def make_op(j, width):
            if j <= n_conv:
                return nn.Conv2d(width, channels[j - 1], kernel_size, stride=strides[j - 1], padding=pad)
            return nn.Linear(width, shapes[j][0])

        self._build(shapes, layer_types, make_op, pool_size=shapes[n_conv][1:])

    @staticmethod
    def depth(channels: Sequence[int] = (32, 64, 64)) -> int:
        """N, the weight layers of a CNN with these conv ``channels``: the convs, the fully connected
        layer (or LSTM stage) and the output layer."""
        if isinstance(channels, (str, bytes)) or not isinstance(channels, Sequence) or not channels:
            raise ValueError(f"channels must be a non-empty sequence of positive ints; got {channels!r}")
        for c in channels:
            check_positive_int("channels", c)
        return len(channels) + 2

    def _check_obs(self, obs, batch_dims):
        if obs.dim() != batch_dims + 3 or tuple(obs.shape[-3:]) != self.obs_shape:
            lead = "(B, H, W, C)" if batch_dims == 1 else "(T, B, H, W, C)"
            raise ValueError(f"obs must have shape {lead} with (H, W, C)={self.obs_shape}; "
                             f"got {tuple(obs.shape)}")

    def _prepare(self, obs, batch_dims):
        self._check_obs(obs, batch_dims)
        scale = self.input_scale
        if scale is None:
            scale = 1 / 255 if obs.dtype == torch.uint8 else 1.0
        x = obs.to(self._compute_dtype(obs.device))
        if scale != 1.0:
            x = x * scale
        return x.movedim(-1, -3)


def _pool_to(size: Sequence[int], target: Sequence[int]) -> nn.Module:
    """Max-pool from spatial ``size`` to ``target`` (identity when they agree)."""
    if tuple(size) == tuple(target):
        return nn.Identity()
    return nn.AdaptiveMaxPool2d(tuple(target))


def _latched(seq: torch.Tensor, init: torch.Tensor, keep: torch.Tensor | None, start: int = 0,
             length: int | None = None) -> torch.Tensor:
    """What a reader sees at each tick: the previous tick's value, zero after a reset.

    seq: ``(T', B, ...)`` values written at consecutive ticks; init: ``(B, ...)`` value latched
    before ``seq[0]``'s tick. The reader's ticks are those of ``seq[start:start + length]``
    (default: all), so it sees ``seq[start-1 : start-1+length]``, with ``init`` in place of
    ``seq[-1]``. keep: ``(length, B)``, 0 where the state is reset before that tick.
    """
    length = seq.shape[0] - start if length is None else length
    if start == 0:
        shifted = torch.cat([init.to(seq.dtype).unsqueeze(0), seq[:length - 1]], dim=0)
    else:
        shifted = seq[start - 1:start - 1 + length]
    if keep is None:
        return shifted
    return shifted * keep.view(*keep.shape, *([1] * (seq.dim() - 2)))


def _as_bool_mask(mask, name: str, batch_size: int | None = None, dims: int = 1) -> torch.Tensor:
    """``mask`` as a bool tensor of ``dims`` axes (the last of length ``batch_size`` when given), or a
    ``ValueError`` naming it: a list of bools is read as one."""
    try:
        mask = torch.as_tensor(mask)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"{name} must be a bool tensor of shape (batch,); got {type(mask).__name__}") from None
    if mask.dtype != torch.bool:
        raise ValueError(f"{name} must be a bool tensor; got dtype {mask.dtype}")
    if mask.dim() != dims or (batch_size is not None and mask.shape[-1] != batch_size):
        want = "(batch,)" if dims == 1 else "(time, batch)"
        raise ValueError(f"{name} must have shape {want} with batch {batch_size}; got {tuple(mask.shape)}")
    return mask


@torch.no_grad()
def greedy_table(net: nn.Module, num_states: int) -> "list[list[int]]":
    """``table[i][j]``: the greedy action (the argmax of the output) of a pipelined net on a toy env whose
    observation is the one-hot state, when ``s_(t-2) = j`` and ``s_(t-1) = i``: the net is fed state ``j``,
    then ``i``, then state 0 at tick ``t`` (which it cannot see; the audit proves it), from
    ``initial_state(1)``, and read at tick ``t``. Such a table is a policy for
    :func:`minirt.regret.two_lag_gain`."""
    check_positive_int("num_states", num_states)
    if getattr(net, "obs_dim", num_states) != num_states:
        raise ValueError(f"num_states must be the net's obs_dim ({net.obs_dim}), its one-hot observation; got {num_states}")
    eye = torch.eye(num_states, dtype=next(net.parameters()).dtype)
    table = []
    for i in range(num_states):
        row = []
        for j in range(num_states):
            out, _ = net.unroll(eye[[j, i, 0]].unsqueeze(1), net.initial_state(1))
            row.append(int(out[2, 0].argmax()))
        table.append(row)
    return table
