"""Inference speed-up of pipelined layers: one action, computed four ways, timed.

For an N-layer MLP of width H (ReLU; the paper's figure 1a uses H = 256, batch 1):

(a) ``sequential``: the ordinary forward pass, layer after layer: N calls of the very kernel a
    pipelined tick makes once (``torch.baddbmm`` on per-layer views of the same prepared weights,
    made before timing), so at N = 1 it *is* the tick, and the speed-up measures pipelining
    alone, not an implementation difference;
(b) ``stacked``: one pipeline tick of all layers as a single ``torch.baddbmm`` over the stacked
    weights ``(N, H, H)``: layer j reads the latched output of layer j-1;
(c) ``blockdiag``: the paper's method: the latched inputs concatenated into one ``(B, N*H)``
    row, times one ``(N*H, N*H)`` block matrix (block-diagonal without skips);
(d) ``blocksparse``: the same block matrix as a sparse (BSR) tensor;
(e) ``carried``: (b) as a net must run it, carrying its latches to the next tick: a new ``(N+1, B, H)``
    buffer, the observation copied into its first row, the product written into the others (``out=``),
    ReLU, and the rows handed on as the next tick's latches, a dict of N tensors like a net's state.
    (b) times the product alone on latches made once; (e) is the least a tick that returns a state
    does here, the floor to hold :class:`minirt.PipelinedMLP`'s tick against.

With ``skip="proj-to-action"`` the output layer also reads the observation and every hidden
layer: (b) adds one matmul of the concatenated latches with the stacked projections, (c) and
(d) get the extra blocks in their last block row.

A pipelined *action* is one tick (all layers at once); a sequential action is N layers one after
the other. Speed-up % = (t_sequential / t_method - 1) * 100: the paper reports speed-ups in %
without a formula, and this is the plain reading (the time saved per action relative to the
pipelined time); the ideal is (N - 1) * 100 %.

Two bounds are recorded. ``roofline_tick_s`` is the time to stream every weight from main memory (bytes /
the bandwidth of a large copy) or to do every multiply-add (flops / measured matmul throughput), whichever
is longer. It is no lower bound where the weights fit in the caches: a tick reads its weights again and
again, so there they come from cache, faster; ``read_s`` is the measured time of one warm
read of all of them (a sum), the reads no batch-1 tick avoids. It is a measured time, not a proven
bound: a kernel could read faster than ``torch.sum`` does.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from dataclasses import dataclass

import torch

from .checks import check_positive_int, write_json
from .provenance import record

METHODS = ("sequential", "stacked", "blockdiag", "blocksparse", "carried", "net_tick", "net_layers", "net_pass")
"""The methods timed, the five kernels first, then minirt's own :class:`minirt.PipelinedMLP` (the class the
agents act through) with the same weights. ``net_tick`` is one tick of ``net(obs, state)`` (its stacked tick,
as the agents act, without gradients), ``net_layers`` the same tick on its per-layer path (``fast_tick =
False``, the reference, as every tick ran before the stacked one), ``net_pass`` its ordinary forward pass
``net.instantaneous(obs)``."""
NET_METHODS = ("net_tick", "net_layers", "net_pass")
KERNELS = ("sequential", "stacked", "blockdiag", "blocksparse")
"""The four ways of computing one action that :func:`summary_table` compares (``carried`` is (b) with its
latches carried, the floor for a net's tick, read in :func:`net_table`)."""
MAX_BLOCK_ELEMENTS = 2 ** 26
"""Block methods are skipped (recorded as null) when the (N*H)^2 block matrix has more elements
than this (256 MB in float32): at H=256 that is N > 32."""
SPEEDUP_SKIPS = ("none", "proj-to-action")

__all__ = ["METHODS", "KERNELS", "PipelineWeights", "machine_description", "measure_bandwidth", "measure_matmul",
           "measure_read_bandwidth", "measure_call", "run_method", "time_method", "time_methods", "net_from_weights",
           "benchmark", "summary_table", "net_table", "net_findings", "bound_table", "call_model", "call_table", "cache_sizes", "fits_in", "write_results"]


@dataclass
class PipelineWeights:
    """Weights of an N-layer, width-H MLP in the layouts each method needs.

    ``W[j]`` is ``(H, H)`` (out x in) for layer j+1, ``b[j]`` ``(H,)``; ``P`` (with skips) is the
    output layer's projections of the observation and hidden layers 1..N-2, ``(N-1, H, H)``.
    """
    W: torch.Tensor
    b: torch.Tensor
    P: torch.Tensor | None
    skip: str

    @classmethod
    def random(cls, num_layers: int, hidden: int = 256, skip: str = "none", seed: int = 0, device="cpu",
               dtype=torch.float32) -> "PipelineWeights":
        if skip not in SPEEDUP_SKIPS:
            raise ValueError(f"skip must be one of {SPEEDUP_SKIPS} for the speed-up methods; got {skip!r}")
        if num_layers < 1 or hidden < 1:
            raise ValueError(f"num_layers and hidden must be >= 1; got {num_layers}, {hidden}")
        g = torch.Generator().manual_seed(seed)
        scale = hidden ** -0.5
        W = (torch.randn(num_layers, hidden, hidden, generator=g) * scale).to(device, dtype)
        b = (torch.randn(num_layers, hidden, generator=g) * 0.1).to(device, dtype)
        P = None
        if skip == "proj-to-action" and num_layers > 1:
            P = (torch.randn(num_layers - 1, hidden, hidden, generator=g) * scale).to(device, dtype)
        return cls(W, b, P, skip)

    @classmethod
    def from_net(cls, net) -> "PipelineWeights":
        """Take the weights of a :class:`minirt.PipelinedMLP` whose layers all have width H."""
        ops = [layer.op for layer in net.layers]
        H = ops[0].weight.shape[0]
        W = torch.stack([op.weight[:, :H] for op in ops]).detach()
        b = torch.stack([op.bias for op in ops]).detach()
        if net.skip not in SPEEDUP_SKIPS:
            raise ValueError(f"from_net supports skip in {SPEEDUP_SKIPS}; got {net.skip!r}")
        P = None
        if net.skip == "proj-to-action" and net.num_layers > 1:
            P = ops[-1].weight[:, H:].detach().reshape(H, net.num_layers - 1, H).permute(1, 0, 2).contiguous()
        return cls(W, b, P, net.skip)

    @property
    def num_layers(self) -> int:
        return self.W.shape[0]

    @property
    def hidden(self) -> int:
        return self.W.shape[1]

    def block_matrix(self) -> torch.Tensor:
        """``(N*H, N*H)``: row block j holds layer j+1's weights on the column blocks it reads."""
        N, H = self.num_layers, self.hidden
        M = torch.zeros(N * H, N * H, dtype=self.W.dtype, device=self.W.device)
        for j in range(N):
            M[j * H:(j + 1) * H, j * H:(j + 1) * H] = self.W[j]
        if self.P is not None:
            for i in range(N - 1):  # output layer reads latch i (0 = observation, i = hidden i)
                M[(N - 1) * H:, i * H:(i + 1) * H] += self.P[i]
        return M


def net_from_weights(w: PipelineWeights):
    """The :class:`minirt.PipelinedMLP` of width H (observation, hidden layers and output alike) with
    ``w``'s weights: its outputs are those of the four methods (tested)."""
    from .nets import PipelinedMLP

    N, H = w.num_layers, w.hidden
    net = PipelinedMLP(H, H, hidden=H, num_layers=N, skip=w.skip).to(device=w.W.device, dtype=w.W.dtype)
    with torch.no_grad():
        for j, layer in enumerate(net.layers):
            layer.op.weight.zero_()
            layer.op.weight[:, :H] = w.W[j]
            layer.op.bias.copy_(w.b[j])
        if w.P is not None:  # the output layer reads h_(N-1), then the observation and h1..h_(N-2)
            net.layers[-1].op.weight[:, H:] = w.P.permute(1, 0, 2).reshape(H, (N - 1) * H)
    return net


# ----------------------------------------------------------------------------- the four methods
def sequential_action(w: PipelineWeights, x: torch.Tensor, prepared=None) -> torch.Tensor:
    """(a) The ordinary forward pass on observation ``x`` ``(1, B, H)``: all N layers in turn.

    ``prepared`` (from :func:`prepare`): per-layer views of the transposed weights and biases; each
    layer is one ``torch.baddbmm`` on its slice, the kernel :func:`stacked_tick` calls once for all.
    Returns ``(1, B, H)``."""
    Wt, bias = prepared if prepared is not None else prepare(w, "sequential")
    if w.P is not None:
        return _sequential_with_projections(w, x, Wt, bias)
    last = w.num_layers - 1
    h = x
    for j in range(last):
        h = torch.baddbmm(bias[j], h, Wt[j]).relu_()
    return torch.baddbmm(bias[last], h, Wt[last])


def _sequential_with_projections(w, x, Wt, bias):
    """:func:`sequential_action` with ``proj-to-action``: the output layer also projects the
    observation and hidden layers 1..N-2."""
    N = w.num_layers
    h, hidden = x, [x]
    for j in range(N - 1):
        h = torch.baddbmm(bias[j], h, Wt[j]).relu_()
        hidden.append(h)
    out = torch.baddbmm(bias[N - 1], h, Wt[N - 1])
    out += torch.cat(hidden[:N - 1], dim=2) @ w._P_flat
    return out


def stacked_tick(w: PipelineWeights, latches: torch.Tensor, prepared) -> torch.Tensor:
    """(b) One tick: ``latches`` ``(N, B, H)`` (observation, h1..h_{N-1}) -> new outputs ``(N, B, H)``
    (h1..h_{N-1}, then the action). ``prepared``: ``W.transpose(1, 2)`` and the biases as
    ``(N, 1, H)``, made once by :func:`prepare`."""
    Wt, bias = prepared
    y = torch.baddbmm(bias, latches, Wt)
    if w.P is not None:
        y[-1] += latches[:-1].transpose(0, 1).reshape(latches.shape[1], -1) @ w._P_flat
    if len(y) > 1:
        y[:-1].relu_()
    return y


def carried_tick(w: PipelineWeights, observation: torch.Tensor, latches: torch.Tensor, prepared) -> torch.Tensor:
    """(e) One tick that makes the next tick's latches: ``observation`` ``(B, H)``, ``latches`` ``(N, B, H)``
    (what this tick reads: the observation of the previous tick, h1..h_{N-1}) -> a new buffer ``(N + 1, B,
    H)``: the observation, h1..h_{N-1}, the action; its first N rows are the next tick's ``latches``.
    ``prepared`` as in :func:`stacked_tick`."""
    Wt, bias = prepared
    n = w.num_layers
    buffer = torch.empty((n + 1, *observation.shape), dtype=observation.dtype, device=observation.device)
    buffer[0].copy_(observation)
    torch.baddbmm(bias, latches, Wt, out=buffer[1:])
    if w.P is not None:
        buffer[-1] += latches[:-1].transpose(0, 1).reshape(latches.shape[1], -1) @ w._P_flat
    if n > 1:
        buffer[1:n].relu_()
    return buffer


def block_tick(w: PipelineWeights, row: torch.Tensor, M, bias_row: torch.Tensor, sparse: bool) -> torch.Tensor:
    """(c, d) One tick: ``row`` ``(B, N*H)`` latches side by side, times the block matrix
    (``M`` transposed and dense for (c); ``M`` itself, sparse, for (d))."""
    if sparse:
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
            y = torch.sparse.mm(M, row.T).T + bias_row
    else:
        y = torch.addmm(bias_row, row, M)
    H = w.hidden
    y[:, :-H].relu_()
    return y


def prepare(w: PipelineWeights, method: str):
    """Precompute the layouts a method needs (not timed)."""
    if method in ("stacked", "sequential", "carried"):
        if w.P is not None:
            w._P_flat = w.P.permute(0, 2, 1).reshape(-1, w.hidden).contiguous()  # (N-1)*H x H
        Wt, bias = w.W.transpose(1, 2).contiguous(), w.b.unsqueeze(1).contiguous()
        if method != "sequential":
            return Wt, bias
        return [Wt[j:j + 1] for j in range(w.num_layers)], [bias[j:j + 1] for j in range(w.num_layers)]
    if method in ("blockdiag", "blocksparse"):
        M = w.block_matrix()
        if method == "blockdiag":
            return M.T.contiguous()
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
            return M.to_sparse_bsr((w.hidden, w.hidden)) if w.W.device.type == "cuda" else M.to_sparse_csr()
    return None


def run_method(w: PipelineWeights, method: str, latches: torch.Tensor, prepared=None) -> torch.Tensor:
    """One action of ``method``.

    ``latches`` ``(N, B, H)`` holds what the layers read: the observation, then h1..h_{N-1}.
    Pipelined methods return the tick's new outputs ``(N, B, H)`` (h1..h_{N-1}, then the action);
    ``sequential`` returns the action ``(1, B, H)`` of a full forward pass on ``latches[:1]``.
    """
    if method not in METHODS or method in NET_METHODS:
        raise ValueError(f"method must be one of {(*KERNELS, 'carried')} (the nets are timed by time_method); "
                         f"got {method!r}")
    prepared = prepare(w, method) if prepared is None else prepared
    if method == "sequential":
        return sequential_action(w, latches[:1], prepared)
    N, B, H = latches.shape
    if method == "stacked":
        return stacked_tick(w, latches, prepared)
    if method == "carried":  # the tick's new outputs, as the others return them
        return carried_tick(w, latches[0], latches, prepared)[1:]
    row = latches.transpose(0, 1).reshape(B, N * H)
    y = block_tick(w, row, prepared, w.b.reshape(-1), sparse=method == "blocksparse")
    return y.reshape(B, N, H).transpose(0, 1)


# ----------------------------------------------------------------------------- timing
def machine_description() -> dict:
    """CPU model, cores, torch version, GPU name (if any)."""
    from .provenance import cpu_model

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "torch": torch.__version__, "gpu": gpu,
            "platform": platform.platform(), "python": platform.python_version(), "caches": cache_sizes()}


def cache_sizes() -> dict[str, int]:
    """The data caches one core of this CPU reaches, ``{"L1": bytes, "L2": bytes, "L3": bytes}``, as Linux
    lists them for CPU 0 (``/sys/devices/system/cpu/cpu0/cache``); ``{}`` where it does not."""
    from pathlib import Path

    sizes = {}
    units = {"K": 2**10, "M": 2**20, "G": 2**30}
    for index in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index[0-9]*")):
        try:
            kind, level = (index / "type").read_text().strip(), (index / "level").read_text().strip()
            size = (index / "size").read_text().strip()
            if kind in ("Data", "Unified") and level.isdigit() and size[:-1].isdigit() and size[-1] in units:
                sizes[f"L{level}"] = int(size[:-1]) * units[size[-1]]
        except OSError:
            continue
    return sizes


def fits_in(weight_bytes: int, caches: dict) -> str:
    """The smallest cache of ``caches`` (:func:`cache_sizes`) that holds ``weight_bytes``, or ``"memory"``
    (no cache holds them; ``"unknown"`` where the caches were not recorded)."""
    if not caches:
        return "unknown"
    for name in sorted(caches, key=lambda n: caches[n]):
        if weight_bytes <= caches[name]:
            return name
    return "memory"


def _timeit(fn, repeats: int, min_time: float) -> list[float]:
    """Seconds per call, one number per repeat: the median block of ``torch.utils.benchmark``'s
    ``blocked_autorange`` (it warms up, sizes its blocks to run at least ``min_time`` in all, and
    synchronises CUDA), at the thread count set when it is called."""
    from torch.utils.benchmark import Timer

    timer = Timer(stmt="fn()", globals={"fn": fn}, num_threads=torch.get_num_threads())
    return [timer.blocked_autorange(min_run_time=min_time).median for _ in range(repeats)]


def measure_bandwidth(device="cpu", megabytes: int = 256, repeats: int = 5) -> float:
    """Memory bandwidth in GB/s: a large tensor copied (read + write counted)."""
    device = torch.device(device)
    n = megabytes * 2 ** 20 // 4
    a, b = torch.ones(n, device=device), torch.empty(n, device=device)
    times = _timeit(lambda: b.copy_(a), repeats, 0.2)
    return 2 * n * 4 / min(times) / 1e9


def measure_read_bandwidth(device="cpu", megabytes: int = 256, repeats: int = 5) -> float:
    """Read bandwidth from main memory in GB/s: a sum over a tensor far larger than any cache (read only,
    as a batch-1 tick reads its weights)."""
    device = torch.device(device)
    a = torch.ones(megabytes * 2 ** 20 // 4, device=device)
    return a.numel() * 4 / min(_timeit(a.sum, repeats, 0.2)) / 1e9


def measure_call(device="cpu", repeats: int = 5) -> float:
    """Seconds of one ``torch.baddbmm`` call on one-element tensors: what a kernel call costs beyond its
    arithmetic and its reads (dispatch, allocation; on a GPU, the launch)."""
    device = torch.device(device)
    a, b, c = (torch.ones(1, 1, 1, device=device) for _ in range(3))

    def calls():  # ten calls a timing, so that the no_grad region around them is not counted
        with torch.no_grad():
            for _ in range(10):
                torch.baddbmm(a, b, c)

    return statistics.median(_timeit(calls, repeats, 0.05)) / 10


def measure_matmul(device="cpu", size: int = 1024, repeats: int = 5) -> float:
    """Matmul throughput in GFLOP/s on ``size x size`` float32 matrices."""
    device = torch.device(device)
    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    times = _timeit(lambda: a @ b, repeats, 0.2)
    return 2 * size ** 3 / min(times) / 1e9


def _method_fn(w: PipelineWeights, method: str, batch: int, cuda_graph: bool = False):
    """A call of ``method`` at ``batch``, ready to time: its inputs and layouts made beforehand."""
    device = w.W.device
    N, H = w.num_layers, w.hidden
    latches = torch.randn(N, batch, H, device=device, dtype=w.W.dtype)
    prepared = None if method in NET_METHODS else prepare(w, method)
    if method in NET_METHODS:  # minirt's own net, called as the agents call it (no gradients)
        net, observation = net_from_weights(w), latches[0]
        net.fast_tick = method != "net_layers"
        if method == "net_pass":
            def fn():
                with torch.no_grad():
                    return net.instantaneous(observation)
        else:
            held = [net.initial_state(batch)]

            def fn():
                with torch.no_grad():
                    out, held[0] = net(observation, held[0])
                return out
    elif method == "sequential":  # its input is the observation alone, made ready like the tick's latches
        observation = latches[:1].contiguous()

        def fn():
            with torch.no_grad():
                return sequential_action(w, observation, prepared)
    elif method == "stacked":  # called directly too: neither side pays run_method's dispatch
        def fn():
            with torch.no_grad():
                return stacked_tick(w, latches, prepared)
    elif method == "carried":  # the latches of each tick come from the last, and leave as a state dict
        observation, keys = latches[0], ["obs"] + [f"h{i}" for i in range(1, N)]
        held = [torch.cat([latches, latches[:1]])]

        def fn():
            with torch.no_grad():
                buffer = carried_tick(w, observation, held[0][:N], prepared)
                rows = buffer.unbind(0)
                held[0] = buffer
                return rows[N], dict(zip(keys, rows[:N]))
    else:
        def fn():
            with torch.no_grad():
                return run_method(w, method, latches, prepared)
    if cuda_graph and device.type == "cuda" and method not in NET_METHODS + ("carried",):  # as a net runs
        for _ in range(3):
            fn()
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph):
            fn()
        fn = graph.replay
    return fn


def _read_fn(w: PipelineWeights):
    """A call that reads every weight of ``w`` once (a sum), the reads a batch-1 tick cannot avoid."""
    tensors = [w.W] + ([w.P] if w.P is not None else [])

    def fn():
        with torch.no_grad():
            return [t.sum() for t in tensors]
    return fn


def time_method(w: PipelineWeights, method: str, batch: int, repeats: int = 7, min_time: float = 0.05,
                cuda_graph: bool = False) -> list[float]:
    """Seconds per action of ``method`` (a list, one per repeat)."""
    return _timeit(_method_fn(w, method, batch, cuda_graph), repeats, min_time)


def time_methods(w: PipelineWeights, methods, batch: int, repeats: int = 7, min_time: float = 0.05,
                 cuda_graph: bool = False) -> dict[str, list[float]]:
    """``{method: seconds per action, one per repeat}``, the methods interleaved: each repeat times every
    method once, in turn, so that the repeats of two methods are pairs taken moments apart (their ratio,
    repeat by repeat, cancels what the machine's speed did in between)."""
    fns = {m: _method_fn(w, m, batch, cuda_graph) for m in methods}
    times: dict[str, list[float]] = {m: [] for m in methods}
    for _ in range(repeats):
        for m, fn in fns.items():
            times[m] += _timeit(fn, 1, min_time)
    return times


PAIRED_RATIOS = {"net_tick_over_stacked": ("net_tick", "stacked"), "net_tick_over_carried": ("net_tick", "carried"),
                 "carried_over_stacked": ("carried", "stacked"), "net_pass_over_net_tick": ("net_pass", "net_tick"),
                 "net_layers_over_net_tick": ("net_layers", "net_tick"),
                 "sequential_over_stacked": ("sequential", "stacked")}
"""The ratios ``a / b`` of two methods' times that :func:`benchmark` records repeat by repeat. They say how
much slower minirt's net is than the lean tick and than the lean tick that carries its latches, what carrying
them costs, and how much faster its tick is than its own forward pass
and than its per-layer tick."""


MAX_WEIGHT_BYTES = 4 * 2**30
"""The most weight memory :func:`benchmark` allocates for one net (bytes)."""


def check_device(device) -> torch.device:
    """``device`` as a ``torch.device`` this machine has, or a ``ValueError`` naming it."""
    try:
        device = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device must be 'cpu' or 'cuda[:index]'; got {device!r}") from None
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise ValueError(f"device {device} was asked for, but this machine has no CUDA device (use --device cpu)")
        if device.index is not None and device.index >= count:
            raise ValueError(f"device {device} does not exist: this machine has {count} CUDA device(s), 0..{count - 1}")
    elif device.type != "cpu":
        raise ValueError(f"device must be 'cpu' or 'cuda[:index]'; got {str(device)!r}")
    return device


def benchmark(layers=(1, 2, 3, 5, 10, 20, 30, 50, 100), batches=(1, 64), threads=(1, 2), hidden: int = 256,
              methods=METHODS, skip: str = "none", device="cpu", repeats: int = 7, min_time: float = 0.05,
              cuda_graph: bool = False, progress: bool = True) -> dict:
    """Time every method over the grid; returns a JSON-ready dict with the machine and roofline.
    Refused with a ``ValueError`` naming the argument, before anything is timed: a count below one, a
    device this machine does not have, a net whose weights would not fit in ``MAX_WEIGHT_BYTES``."""
    device = check_device(device)
    layers, batches, threads = (tuple(check_positive_int(name, v) for v in values) for name, values in
                                (("layers", layers), ("batches", batches), ("threads", threads)))
    hidden, repeats = check_positive_int("hidden", hidden), check_positive_int("repeats", repeats)
    if not (layers and batches and threads):
        raise ValueError("layers, batches and threads must each list at least one value")
    largest = max(layers) * hidden * hidden * 4 * (2 if skip != "none" else 1)
    if largest > MAX_WEIGHT_BYTES:
        raise ValueError(f"hidden={hidden} with {max(layers)} layers needs about {largest / 2**30:,.1f} GiB of weights; "
                         f"the benchmark allows {MAX_WEIGHT_BYTES / 2**30:.0f} GiB")
    old_threads = torch.get_num_threads()
    rows = []
    grid = [(t, b, n) for t in (threads if device.type == "cpu" else (old_threads,)) for b in batches for n in layers]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(grid), unit="config")
    roof = {}
    try:
        for t, b, n in grid:
            torch.set_num_threads(t)
            if t not in roof:
                roof[t] = {"bandwidth_gbs": measure_bandwidth(device), "matmul_gflops": measure_matmul(device),
                           "read_bandwidth_gbs": measure_read_bandwidth(device), "call_s": measure_call(device)}
            w = PipelineWeights.random(n, hidden, skip=skip, device=device)
            weight_bytes = (w.W.numel() + (w.P.numel() if w.P is not None else 0)) * 4
            flops = 2 * b * (w.W.numel() + (w.P.numel() if w.P is not None else 0))
            least = max(weight_bytes / (roof[t]["bandwidth_gbs"] * 1e9), flops / (roof[t]["matmul_gflops"] * 1e9))
            row = {"threads": t, "batch": b, "layers": n, "hidden": hidden, "skip": skip,
                   "roofline_tick_s": least, "weight_bytes": weight_bytes}
            timed = [m for m in methods if not (m.startswith("block") and (n * hidden) ** 2 > MAX_BLOCK_ELEMENTS)]
            times = time_methods(w, timed, b, repeats=repeats, min_time=min_time, cuda_graph=cuda_graph)
            # every weight read once, warm (read again and again, as ticks do): the least time any tick of
            # this net takes here, whatever its kernel, unless it reads faster than a plain sum does
            row["read_s"] = statistics.median(_timeit(_read_fn(w), repeats, min_time))
            for m in methods:
                if m not in times:
                    row[m] = None  # the block matrix would not fit comfortably
                    continue
                row[m] = {"median_s": statistics.median(times[m]), "min_s": min(times[m]), "max_s": max(times[m]),
                          "repeats_s": times[m]}
            for name, (a, c) in PAIRED_RATIOS.items():
                if a in times and c in times:
                    ratios = sorted(x / y for x, y in zip(times[a], times[c]))
                    row[name] = {"median": statistics.median(ratios), "min": ratios[0], "max": ratios[-1]}
            t_seq = row["sequential"]["median_s"] if row.get("sequential") else None
            for m in methods:
                if row[m] is None:
                    continue
                if m != "sequential" and t_seq:
                    row[m]["speedup_pct"] = (t_seq / row[m]["median_s"] - 1) * 100
                row[m]["roofline_fraction"] = least / row[m]["median_s"] * (n if m == "sequential" else 1)
            row["ideal_speedup_pct"] = (n - 1) * 100
            rows.append(row)
            if bar is not None:
                bar.update(1)
    finally:
        torch.set_num_threads(old_threads)
        if bar is not None:
            bar.close()
    return {"machine": machine_description(), "device": str(device), "cuda_graph": cuda_graph,
            "roofline": {str(k): v for k, v in roof.items()}, "results": rows}


def _rows(data: dict, layers, batch: int, threads: int, needs=("stacked", "sequential", "read_s")):
    """The stored rows at ``layers`` (None: every depth), ``batch`` and ``threads`` that hold every measurement
    in ``needs``."""
    return [r for r in data["results"] if (layers is None or r["layers"] in layers) and r["batch"] == batch
            and r["threads"] == threads and all(r.get(k) for k in needs)]


def summary_table(data: dict, layers=(3, 10, 30, 100), batch: int = 1, threads: int = 1):
    """A :class:`minirt.results.Table` of the median time per action (us) of each method, the
    stacked tick's speed-up over the sequential pass, the ideal one and the roofline, for the chosen rows."""
    from .results import Table

    kernels = KERNELS
    header = ["N", *(f"{m} (us)" for m in kernels), "stacked speed-up", "ideal speed-up", "roofline (us)"]
    body = []
    for r in _rows(data, layers, batch, threads, needs=()):
        cells = [f"{r[m]['median_s'] * 1e6:.1f}" if r.get(m) else "-" for m in kernels]
        sp = r["stacked"].get("speedup_pct") if r.get("stacked") else None
        body.append([str(r["layers"]), *cells, "-" if sp is None else f"{sp:.0f}%",
                     f"{r['ideal_speedup_pct']}%", f"{r['roofline_tick_s'] * 1e6:.1f}"])
    return Table(header, body, caption=f"median time per action, batch {batch}, {threads} thread(s)",
                 numeric=header)


def net_table(data: dict, layers=(3, 10, 30, 100), batch: int = 1, threads: int = 1):
    """A :class:`minirt.results.Table` of minirt's own :class:`minirt.PipelinedMLP` beside the lean
    kernels, for the chosen rows: the median time per action (us) of its tick (``net_tick``), of the lean
    tick that carries its latches (``carried``) and of the lean stacked product (``stacked``), and the
    paired ratios (:data:`PAIRED_RATIOS`; the median over the repeats, and for the first also its range):
    its tick over the carried one, the carried tick over the product alone, its own forward pass over its
    tick, and its per-layer tick over its stacked one. Rows stored before ``carried`` was timed show "-" there."""
    from .results import Table

    def ratio(r, name):
        v = r.get(name)
        return "-" if v is None else f"{v['median']:.2f} ({v['min']:.2f}-{v['max']:.2f})"

    def micros(r, m):
        return f"{r[m]['median_s'] * 1e6:.1f}" if r.get(m) else "-"

    def median(r, name):
        v = r.get(name)
        return "-" if v is None else f"{v['median']:.2f}"

    header = ["N", "net tick (us)", "carried (us)", "stacked (us)", "net tick / carried", "carried / stacked",
              "net pass / net tick", "per-layer / net tick"]
    body = []
    for r in _rows(data, layers, batch, threads, needs=("net_tick",)):
        body.append([str(r["layers"]), *(micros(r, m) for m in ("net_tick", "carried", "stacked")),
                     ratio(r, "net_tick_over_carried"),
                     *(median(r, name) for name in ("carried_over_stacked", "net_pass_over_net_tick",
                                                    "net_layers_over_net_tick"))])
    return Table(header, body, numeric=header,
                 caption=f"minirt.PipelinedMLP (width = hidden = output, as the kernels), batch {batch}, {threads} "
                 "thread(s): median time per action, and the medians of the ratios of paired repeats (for the "
                 "net's tick over the carried one also their range, min-max)")


def net_findings(data: dict, min_layers: int = 3, batch: int = 1, threads: int = 1) -> dict:
    """What the stored rows with at least ``min_layers`` layers (and a timed net) say of minirt's net, from
    the medians of the paired ratios (:data:`PAIRED_RATIOS`). Returns a dict: ``layers`` (the rows read),
    ``most_over_stacked`` and ``most_over_carried`` (the largest ratio of the net's tick to the lean product
    and to the lean carried tick, each as ``(ratio, N)``; None where no row has it), ``carried_over_stacked``
    (``(least, most)`` of what carrying the latches costs), ``pass_not_slower`` (the N where the net's forward
    pass is not slower than its tick) and ``least_layers_gain`` (the smallest per-layer tick / stacked tick)."""
    rows = [r for r in _rows(data, None, batch, threads, needs=("net_tick",)) if r["layers"] >= min_layers]

    def most(name):
        found = [(r[name]["median"], r["layers"]) for r in rows if r.get(name)]
        return max(found) if found else None

    carried = [r["carried_over_stacked"]["median"] for r in rows if r.get("carried_over_stacked")]
    gains = [r["net_layers_over_net_tick"]["median"] for r in rows if r.get("net_layers_over_net_tick")]
    return {"layers": [r["layers"] for r in rows], "most_over_stacked": most("net_tick_over_stacked"),
            "most_over_carried": most("net_tick_over_carried"),
            "carried_over_stacked": (min(carried), max(carried)) if carried else None,
            "pass_not_slower": [r["layers"] for r in rows if r.get("net_pass_over_net_tick")
                                and r["net_pass_over_net_tick"]["median"] <= 1],
            "least_layers_gain": min(gains) if gains else None}


def bound_table(data: dict, layers=(1, 3, 10, 30, 100), batch: int = 1, threads: int = 1):
    """A :class:`minirt.results.Table` of the reads a tick cannot avoid beside the stacked tick: its weights
    (MiB), the smallest cache that holds them (:func:`fits_in`), the measured warm read of all of them
    (``read_s``, us, and its rate in GB/s), the time main memory's read bandwidth needs for them (us), the
    stacked tick (us) and its ratio to the warm read."""
    from .results import Table

    roof = data["roofline"][str(threads)]
    caches = data["machine"].get("caches", {}) if isinstance(data.get("machine"), dict) else {}
    header = ["N", "weights (MiB)", "fits in", "warm read (us)", "warm read (GB/s)", "from memory (us)",
              "stacked (us)", "stacked / warm read"]
    body = []
    for r in _rows(data, layers, batch, threads):
        from_memory = r["weight_bytes"] / (roof["read_bandwidth_gbs"] * 1e9)
        body.append([str(r["layers"]), f"{r['weight_bytes'] / 2**20:.2f}", fits_in(r["weight_bytes"], caches),
                     f"{r['read_s'] * 1e6:.1f}", f"{r['weight_bytes'] / r['read_s'] / 1e9:.1f}",
                     f"{from_memory * 1e6:.1f}", f"{r['stacked']['median_s'] * 1e6:.1f}",
                     f"{r['stacked']['median_s'] / r['read_s']:.2f}"])
    return Table(header, body, numeric=[h for h in header if h != "fits in"],
                 caption=f"the reads a tick cannot avoid, batch {batch}, {threads} thread(s); main memory reads "
                 f"{roof['read_bandwidth_gbs']:.1f} GB/s (a sum over 256 MiB)")


def call_model(data: dict, layers=(3, 10, 30, 100), batch: int = 1, threads: int = 1) -> dict:
    """The per-call reading of the gain, from the stored measurements.

    A sequential pass makes N kernel calls, a stacked tick one, and both read the same weights. Say one call
    costs ``c`` beyond its work and one layer's work costs ``r``: then ``t_sequential = N (c + r)``,
    ``t_stacked = c + N r``, and the gain ``N (c + r) / (c + N r)`` grows with N but stays below ``1 + c / r``
    (for every N, where c > 0). Read from a row: the saved time per saved call ``c = (t_sequential -
    t_stacked) / (N - 1)`` and ``r = (t_stacked - c) / N`` (the two times from the medians of the paired
    ratios). Returns ``{"call_s": one minimal kernel call measured alone (:func:`measure_call`), "rows":
    [{layers, c_s, r_s, gain, cap}]}``, to set the ``c`` read from the gains beside the one measured alone."""
    roof = data["roofline"][str(threads)]
    rows = []
    for r in _rows(data, layers, batch, threads):
        n, stacked = r["layers"], r["stacked"]["median_s"]
        if n < 2:
            continue
        gain = (r["sequential_over_stacked"]["median"] if r.get("sequential_over_stacked")
                else r["sequential"]["median_s"] / stacked)
        c = (gain - 1) * stacked / (n - 1)
        per_layer = (stacked - c) / n
        rows.append({"layers": n, "c_s": c, "r_s": per_layer, "gain": gain,
                     "cap": 1 + c / per_layer if per_layer > 0 else float("inf")})
    return {"call_s": roof.get("call_s"), "rows": rows}


def call_table(model: dict):
    """:func:`call_model`'s rows as a :class:`minirt.results.Table`."""
    from .results import Table

    header = ["N", "gain t_seq / t_stacked", "c: saved per call (us)", "r: per layer (us)", "cap 1 + c/r"]
    body = [[str(r["layers"]), f"{r['gain']:.2f}", f"{r['c_s'] * 1e6:.1f}", f"{r['r_s'] * 1e6:.1f}",
             f"{r['cap']:.2f}"] for r in model["rows"]]
    caption = "the gain read as calls saved, batch 1"
    if model.get("call_s"):
        caption += f"; one minimal kernel call measured alone: {model['call_s'] * 1e6:.1f} us"
    return Table(header, body, numeric=header, caption=caption)


def add_arguments(parser):
    """The ``python -m minirt bench-inference`` flags on ``parser``, their defaults those of
    :func:`benchmark` (the device: CUDA when there is one); returns the command's handler."""
    import inspect

    default = {k: p.default for k, p in inspect.signature(benchmark).parameters.items()}
    parser.add_argument("--layers", type=int, nargs="+", default=list(default["layers"]))
    parser.add_argument("--batches", type=int, nargs="+", default=list(default["batches"]))
    parser.add_argument("--threads", type=int, nargs="+", default=list(default["threads"]), help="CPU threads to try")
    parser.add_argument("--hidden", type=int, default=default["hidden"])
    parser.add_argument("--skip", choices=SPEEDUP_SKIPS, default=default["skip"])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else default["device"])
    parser.add_argument("--cuda-graph", action="store_true", help="replay CUDA graphs (both sides)")
    parser.add_argument("--repeats", type=int, default=default["repeats"])
    parser.add_argument("--out", default=None, help="JSON file to write (atomically)")
    parser.add_argument("--overwrite", action="store_true", help="replace the file --out names if it exists")
    return main


def main(args) -> int:
    """``python -m minirt bench-inference``: time, print the summary table, write the JSON record."""
    from .checks import check_output_file
    from .provenance import command_line

    if args.out:
        check_output_file(args.out, overwrite=args.overwrite)
    start = time.perf_counter()
    measured = benchmark(layers=args.layers, batches=args.batches, threads=args.threads, hidden=args.hidden,
                         skip=args.skip, device=args.device, repeats=args.repeats, cuda_graph=args.cuda_graph)
    data = record(command=command_line(), seed=0, repeats=args.repeats,
                  wall_time_s=round(time.perf_counter() - start, 1), **measured)
    print(summary_table(data, layers=args.layers, batch=args.batches[0], threads=args.threads[0]))
    if args.out:
        write_results(data, args.out)
    return 0


def write_results(data: dict, path) -> None:
    """Write the benchmark JSON atomically (temp file, then rename)."""
    write_json(path, data)
