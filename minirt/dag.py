"""The delayed-layer DAG: a pipelined network unrolled over time, with a timing model.

Nodes are ``(layer, tick)``; layer 0 is the observation read at the start of the tick.
Edges are layer computations (depth 1), identity residuals (depth 0) and an LSTM stage's
own recurrence. A path from the observation ``s_{t-k}`` to the action ``a_t`` crossing L
weight layers must satisfy the paper's constraint (section 3.1)

    L(s_{t-k}, a_t) <= floor(k / delta),

so an action never depends on ``s_t``. Times are exact fractions of environment steps,
so delta may be any positive rational (0.4, 0.5, 1, 1.5, 2, ...).

Timing model (one tick = one macro layer = ``layers_per_tick * delta`` env steps; in
sequential mode one tick is a whole forward pass of ``num_layers * delta`` steps):

- tick ``tau`` starts at time ``tau * D`` and reads the newest observation,
  ``s_floor(tau * D)``, and the values latched at the end of tick ``tau - 1``;
- the m-th layer of a macro layer finishes ``m * delta`` after the tick starts;
- the action applied at env step ``t`` is the newest output finished in ``(t-1, t]``;
  if none finished, the default policy (repeat the last action) acts at step ``t``.

With a fractional delta the lags differ by one between steps (observations arrive at
integer times): the deepest path of a vanilla net sees ``s_{t-ceil(N delta)}`` at best.

Action inputs (``action_layers``, ``num_last_actions=K``): layer j in ``action_layers`` reads,
at tick ``tau``, the outputs of ticks ``tau-1, ..., tau-K`` (the agent's own last K actions)
through one weight layer, undelayed; the output of tick ``sigma`` is the action of env step
``ceil(finish_time(N, sigma))``. The same constraint applies to them: ``a_{t-k}`` may reach
``a_t`` through at most ``floor(k / delta)`` layers (:meth:`action_paths`).
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from dataclasses import dataclass
from fractions import Fraction
from typing import Iterable

from .checks import check_positive_int
from .skips import check_skip, default_residual_layers, layer_sources
from .timing import Timing, as_fraction

__all__ = ["PipelineDAG", "StepTiming", "DelayConstraintError", "MODES", "READS", "net_delta"]

MODES = ("parallel", "sequential")
MAX_NODES = 250_000
"""The largest DAG built ((layers + 1) x ticks nodes; a few seconds at this size). Larger ones are
refused at once."""
READS = ("previous-tick", "same-tick", "both")


class DelayConstraintError(AssertionError):
    """A path lets an action see an observation through more layers than time allows."""


@dataclass(frozen=True)
class StepTiming:
    """What happens at env step ``step``: who acts, and from which observations."""
    step: int
    actor: str                 # "agent" or "default"
    tick: int | None           # the tick whose output is the action (None for the default policy)
    lags: tuple[int, ...]      # observation lags reaching that action (empty for the default policy)


def net_delta(net) -> Fraction:
    """The δ a net runs at, as :meth:`minirt.PipelineDAG.from_net` and :func:`minirt.audit` read it by default: that
    of its own timing (``net.timing``, the one a run built it for), else 1/``layers_per_tick``. A
    ``ValueError`` for a net whose timing is random: no one δ describes it."""
    m = getattr(net, "layers_per_tick", 1)
    own = getattr(net, "timing", None)
    if isinstance(own, Timing) and own.layers_per_tick == m:
        if own.random:
            raise ValueError(f"the net runs at random tick lengths ({own.delta!r}) and is read at a fixed delta "
                             "here: pass delta= (e.g. its shortest tick, min(net.timing.delta.probs))")
        return own.delta
    return Fraction(1, m)


class PipelineDAG:
    """A pipelined (or sequential) network unrolled over time.

    Args:
        num_layers: N, weight layers from observation to action.
        skip: one of :data:`minirt.skips.SKIPS`.
        delta: neural execution time, env steps per layer (any positive rational).
        mode: ``"parallel"`` (pipelined) or ``"sequential"`` (one layer after the other, the
            next forward pass starts when the previous ends).
        layers_per_tick: m, layers grouped into one macro layer (parallel mode).
        residual_layers: layers with an identity residual; default: hidden layers 2..N-1 for
            ``proj-to-action-res``, none otherwise.
        recurrent_layers: LSTM stages (their own state carries over ticks; through ``h`` it
            crosses a weight layer, through the cell ``c`` it does not).
        action_layers: layers that also read the agent's last actions (a net's fully connected
            layers when it has ``last_action_dim > 0``); empty: no action input.
        num_last_actions: K, how many past actions those layers read (0 with no action layers).
        reads: ``"previous-tick"`` (the correct pipeline). ``"same-tick"`` and ``"both"``
            describe *leaky* designs, where a layer reads the output the layer below computes
            in the same tick (alone, or next to the previous tick's, as in the paper's public
            CNN code); ``check()`` rejects them.
        horizon: env steps to unroll (default: long enough to reach the steady state).

    >>> dag = PipelineDAG(3, skip="proj-to-action")
    >>> dag.path_depths()
    {1: (1,), 2: (2,), 3: (3,)}
    """

    def __init__(self, num_layers: int, skip: str = "none", delta=1, mode: str = "parallel",
                 layers_per_tick: int = 1, residual_layers: Iterable[int] | None = None,
                 recurrent_layers: Iterable[int] = (), reads: str = "previous-tick",
                 horizon: int | None = None, action_layers: Iterable[int] = (), num_last_actions: int = 0):
        self.num_layers = n = check_positive_int("num_layers", num_layers)
        self.skip = check_skip(skip)
        self.delta = as_fraction(delta)
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}; got {mode!r}")
        if reads not in READS:
            raise ValueError(f"reads must be one of {READS}; got {reads!r}")
        self.mode, self.reads = mode, reads
        check_positive_int("layers_per_tick", layers_per_tick)
        if mode == "sequential" and layers_per_tick != 1:
            raise ValueError("layers_per_tick applies to mode='parallel' only")
        # m > N is kept as given, as a net built with it runs: all N layers in a tick of m δ env steps
        self.layers_per_tick = n if mode == "sequential" else layers_per_tick
        self.residual_layers = tuple(sorted(default_residual_layers(n, skip) if residual_layers is None
                                            else residual_layers))
        self.recurrent_layers = tuple(sorted(recurrent_layers))
        self.action_layers = tuple(sorted(action_layers))
        self.num_last_actions = check_positive_int("num_last_actions", num_last_actions, minimum=0)
        if bool(self.action_layers) != bool(self.num_last_actions):
            raise ValueError(f"action_layers and num_last_actions go together: got action_layers="
                             f"{self.action_layers}, num_last_actions={num_last_actions}")
        for name, layers in (("residual_layers", self.residual_layers),
                             ("recurrent_layers", self.recurrent_layers), ("action_layers", self.action_layers)):
            bad = [j for j in layers if not (isinstance(j, int) and 1 <= j <= n)]
            if bad:
                raise ValueError(f"{name} must hold layer numbers in 1..{n}; got {bad}")
        self.sources = layer_sources(n, skip)
        self.timing = Timing(self.delta, n, self.layers_per_tick)  # the arithmetic of time, minirt.timing's
        self.stage_of = self.timing.stage_of
        self.tick_duration = self.timing.tick_steps
        if horizon is None:
            horizon = max(12, math.ceil(3 * n * max(self.delta, Fraction(1))) + 4)
        self.horizon = check_positive_int("horizon", horizon)
        self.num_ticks = math.ceil(Fraction(self.horizon) / self.tick_duration) + 1
        nodes = (n + 1) * self.num_ticks
        if nodes > MAX_NODES:
            def short(x) -> str:  # a number of any size, in a few characters
                text = str(x)
                return text if len(text) <= 12 else f"about 10^{len(str(int(x))) - 1}"

            delta = str(self.delta) if len(str(self.delta)) <= 24 else \
                f"({short(self.delta.numerator)})/({short(self.delta.denominator)})"
            raise ValueError(f"PipelineDAG({n}, delta={delta}, horizon={self.horizon}) has {short(nodes)} nodes "
                             f"({n + 1} x {short(self.num_ticks)} ticks), more than the limit of {MAX_NODES:,}: use fewer "
                             "layers, a shorter horizon or a larger delta")
        self._edges = self._make_edges()
        self._reach = self._propagate("observation")
        self._action_reach = self._propagate("action")

    @classmethod
    def from_net(cls, net, delta=None, **kwargs) -> "PipelineDAG":
        """The DAG a minirt net declares (``net.architecture``); ``delta`` defaults to that of the net's own
        timing (``net.timing``, where it is a fixed one), else 1/layers_per_tick, as :func:`minirt.audit` reads it."""
        arch = dict(net.architecture)
        return cls(delta=net_delta(net) if delta is None else delta, **arch, **kwargs)

    # ------------------------------------------------------------------ structure
    def _make_edges(self):
        """edges[(j, tau)] = list of (source node, depth added, kind)."""
        edges = {}
        res, rec = set(self.residual_layers), set(self.recurrent_layers)
        for tau in range(self.num_ticks):
            for j in range(1, self.num_layers + 1):
                incoming = []
                for pos, i in enumerate(self.sources[j - 1]):
                    kind = "main" if pos == 0 else "skip"
                    for src in self._source_nodes(i, j, tau):
                        incoming.append((src, 1, kind))
                        if pos == 0 and j in res:
                            incoming.append((src, 0, "residual"))
                if j in rec and tau > 0:
                    incoming.append(((j, tau - 1), 1, "recurrent"))
                    incoming.append(((j, tau - 1), 0, "cell"))
                edges[(j, tau)] = incoming
        return edges

    def _source_nodes(self, i: int, j: int, tau: int):
        if i == 0:
            return [(0, tau)]
        same_stage = self.stage_of[i] == self.stage_of[j]
        nodes = []
        if same_stage or self.reads in ("same-tick", "both"):
            nodes.append((i, tau))
        if not same_stage and self.reads in ("previous-tick", "both") and tau > 0:
            nodes.append((i, tau - 1))
        return nodes

    def _propagate(self, inputs: str):
        """reach[node] = {source tick: Counter(depth -> number of paths)}, where the sources are the
        observations read at each tick (``inputs="observation"``) or the actions output at each
        tick and read back by the action layers (``"action"``)."""
        reach = {}
        action_layers = set(self.action_layers)
        for tau in range(self.num_ticks):
            reach[(0, tau)] = {tau: Counter({0: 1})} if inputs == "observation" else {}
            for j in range(1, self.num_layers + 1):
                acc = defaultdict(Counter)
                for src, w, _ in self._edges[(j, tau)]:
                    for source_tick, depths in reach[src].items():
                        for d, c in depths.items():
                            acc[source_tick][d + w] += c
                if inputs == "action" and j in action_layers:
                    for sigma in range(max(0, tau - self.num_last_actions), tau):
                        acc[sigma][1] += 1
                reach[(j, tau)] = dict(acc)
        return reach

    # ------------------------------------------------------------------ timing
    def observation_time(self, tick: int) -> int:
        """Index of the observation read at the start of ``tick`` (:meth:`minirt.timing.Timing.observation_time`)."""
        return self.timing.observation_time(tick)

    def finish_time(self, layer: int, tick: int) -> Fraction:
        """Env time (a fraction of steps) at which ``layer`` finishes its computation of ``tick``
        (:meth:`minirt.timing.Timing.finish_time`)."""
        return self.timing.finish_time(layer, tick)

    def _action_tick(self, step: int) -> int | None:
        best = None
        for tau in range(self.num_ticks):
            f = self.finish_time(self.num_layers, tau)
            if step - 1 < f <= step:
                best = tau
            elif f > step:
                break
        return best

    def timeline(self, num_steps: int | None = None) -> list[StepTiming]:
        """Env steps 1..num_steps (default: the horizon): who acts, and which lags reach it."""
        num_steps = self.horizon if num_steps is None else check_positive_int("num_steps", num_steps)
        if num_steps > self.horizon:
            raise ValueError(f"num_steps must be <= horizon={self.horizon}; got {num_steps}")
        rows = []
        for t in range(1, num_steps + 1):
            tau = self._action_tick(t)
            if tau is None:
                rows.append(StepTiming(t, "default", None, ()))
            else:
                lags = tuple(sorted({t - self.observation_time(o) for o in self._reach[(self.num_layers, tau)]}))
                rows.append(StepTiming(t, "agent", tau, lags))
        return rows

    @property
    def throughput(self) -> Fraction:
        """Network outputs per env step."""
        return 1 / self.tick_duration

    @property
    def actions_per_step(self) -> Fraction:
        """Fraction of env steps at which the agent (not the default policy) acts."""
        return min(Fraction(1), self.throughput)

    # ------------------------------------------------------------------ paths
    def _reference_step(self, step: int | None) -> tuple[int, int]:
        if step is None:
            for t in range(self.horizon, 0, -1):
                tau = self._action_tick(t)
                if tau is not None:
                    return t, tau
            raise ValueError(f"no agent action within horizon={self.horizon}; increase it")
        check_positive_int("step", step)
        if step > self.horizon:
            raise ValueError(f"step must be <= horizon={self.horizon}; got {step}")
        tau = self._action_tick(step)
        if tau is None:
            raise ValueError(f"the default policy acts at step {step}; choose an agent step "
                             f"(see timeline())")
        return step, tau

    def paths(self, step: int | None = None) -> dict[int, dict[int, int]]:
        """``{lag k: {layers crossed: number of paths}}`` for the action at env step ``step``.

        ``step=None`` takes the last agent action within the horizon (steady state).
        """
        t, tau = self._reference_step(step)
        out = {}
        for obs_tick, depths in self._reach[(self.num_layers, tau)].items():
            lag = t - self.observation_time(obs_tick)
            merged = out.setdefault(lag, Counter())
            merged.update(depths)
        return {k: dict(sorted(out[k].items())) for k in sorted(out)}

    def path_depths(self, step: int | None = None) -> dict[int, tuple[int, ...]]:
        """``{lag k: sorted distinct numbers of layers on the paths from s_{t-k}}``."""
        return {k: tuple(d) for k, d in self.paths(step).items()}

    def action_step(self, tick: int) -> int:
        """The env step whose action the output of ``tick`` is (the step in which it finishes)."""
        return self.timing.action_step(tick)

    def action_paths(self, step: int | None = None) -> dict[int, dict[int, int]]:
        """``{lag k: {layers crossed: number of paths}}`` from the agent's own action ``a_{t-k}``
        (read back through ``action_layers``) to the action at env step ``step``; empty without
        action inputs. ``step=None``: the last agent action within the horizon."""
        t, tau = self._reference_step(step)
        out = {}
        for sigma, depths in self._action_reach[(self.num_layers, tau)].items():
            out.setdefault(t - self.action_step(sigma), Counter()).update(depths)
        return {k: dict(sorted(out[k].items())) for k in sorted(out)}

    def action_path_depths(self, step: int | None = None) -> dict[int, tuple[int, ...]]:
        """``{lag k: sorted distinct numbers of layers on the paths from a_{t-k}}``."""
        return {k: tuple(d) for k, d in self.action_paths(step).items()}

    def tick_spans(self, step: int | None = None) -> dict[int, tuple[int, ...]]:
        """``{ticks spanned: sorted distinct numbers of layers}`` for the paths reaching the action at
        ``step``: a path from the observation read at tick sigma to the output of tick tau spans
        tau - sigma + 1 ticks. Time does not enter: with tick lengths that vary, this is what stays."""
        _, tau = self._reference_step(step)
        reach = self._reach[(self.num_layers, tau)]
        return dict(sorted((tau - sigma + 1, tuple(sorted(depths))) for sigma, depths in reach.items()))

    def random_lags(self, delta, step: int | None = None) -> dict[int, dict[int, Fraction]]:
        """With tick lengths drawn independently from ``delta`` (a :class:`minirt.timing.RandomDelta`
        or a mapping it reads) instead of this DAG's fixed timing: ``{ticks spanned: distribution of
        the lag in env steps}`` for each path of :meth:`tick_spans`, the action applied when its tick
        ends (:meth:`minirt.timing.RandomDelta.lag`). Needs a DAG of one layer per tick (or
        ``mode="sequential"``)."""
        from .timing import RandomDelta, random_delta

        if self.layers_per_tick != 1 and self.mode != "sequential":
            raise ValueError(f"random_lags needs layers_per_tick=1 (one layer per tick); this DAG has "
                             f"layers_per_tick={self.layers_per_tick}")
        delta = random_delta(delta) if isinstance(delta, str) else RandomDelta(delta)
        if delta is None:
            raise ValueError("random_lags needs random tick lengths, e.g. {1: 0.9, 2: 0.1} or '1:0.9,2:0.1'")
        return {span: delta.lag(span) for span in self.tick_spans(step)}

    def observation_lags(self, step: int | None = None) -> list[int]:
        """Sorted lags k (env steps) whose observation ``s_{t-k}`` reaches the action."""
        return list(self.paths(step))

    def _extreme_path_delay(self, step, pick) -> int:
        items = [(d, k) for k, ds in self.path_depths(step).items() for d in ds]
        if not items:
            raise ValueError(f"no observation reaches the action at step={step} yet: the pipeline of "
                             f"{self.num_layers} layers is still filling (see timeline()); choose a later step")
        target = pick(d for d, _ in items)
        return min(k for d, k in items if d == target)

    def shortest_path_delay(self, step: int | None = None) -> int:
        """Observation delay of the path with the fewest layers (freshest if tied)."""
        return self._extreme_path_delay(step, min)

    def longest_path_delay(self, step: int | None = None) -> int:
        """Observation delay of the path with the most layers (freshest if tied)."""
        return self._extreme_path_delay(step, max)

    def violations(self) -> list[tuple[int, int, int]]:
        """Every ``(step, lag, layers)`` within the horizon with layers > floor(lag / delta), on the
        paths from the observations."""
        return self._violations(self.path_depths)

    def action_violations(self) -> list[tuple[int, int, int]]:
        """The same as :meth:`violations`, on the paths from the agent's own last actions: ``(step,
        lag, layers)`` with layers > floor(age / delta), the age of ``a_{t-k}`` counted from the time
        its tick finished (:meth:`action_age`). That is k itself where ticks finish on a step (integer
        δ; δ = 1/m with N a multiple of m); at δ = 3/2 an action is computed half a step before the
        step it is applied in, and a layer may start on it then."""
        return [v[:3] for v in self._action_violations()]

    def _action_violations(self) -> list[tuple[int, int, int, Fraction]]:
        bad = []
        for row in self.timeline():
            if row.actor == "agent":
                for sigma, depths in self._action_reach[(self.num_layers, row.tick)].items():
                    age = self.action_age(row.step, sigma)
                    bad += [(row.step, row.step - self.action_step(sigma), d, age)
                            for d in sorted(depths) if d > self.timing.allowed_layers(age)]
        return bad

    def action_age(self, step: int, tick: int) -> Fraction:
        """Env time from the end of ``tick`` (when its action exists) to the end of env ``step``."""
        return step - self.finish_time(self.num_layers, tick)

    def _violations(self, depths_at):
        bad = []
        for row in self.timeline():
            if row.actor != "agent":
                continue
            for k, depths in depths_at(row.step).items():
                bad += [(row.step, k, d) for d in depths if d > self.timing.allowed_layers(k)]
        return bad

    def check(self) -> bool:
        """Return True if every path, from an observation or from one of the agent's last actions,
        satisfies L <= floor(k/delta) (for an action, k its age: :meth:`action_age`); otherwise raise :class:`DelayConstraintError` naming the paths."""
        # an action's age counts from when its tick finished (action_age), an observation's from its step
        bad = [("s", t, k, d, k) for t, k, d in self.violations()] + [("a", *v) for v in self._action_violations()]
        if bad:
            delta = f"({self.delta})" if self.delta.denominator != 1 else f"{self.delta}"
            shown = "; ".join(f"step {t}: {x}_(t-{k}) through {d} layer{'s' if d != 1 else ''} > "
                              f"floor({age}/{delta})" for x, t, k, d, age in bad[:5])
            raise DelayConstraintError(f"{len(bad)} paths break the delay constraint ({self!r}): {shown}")
        return True

    def __repr__(self) -> str:
        extra = f", reads={self.reads!r}" if self.reads != "previous-tick" else ""
        if self.num_last_actions:
            extra += f", action_layers={self.action_layers}, num_last_actions={self.num_last_actions}"
        return (f"PipelineDAG(num_layers={self.num_layers}, skip={self.skip!r}, delta={self.delta}, "
                f"mode={self.mode!r}, layers_per_tick={self.layers_per_tick}{extra})")

    # ------------------------------------------------------------------ drawing
    def draw(self, ax=None, step: int | None = None, window: int | None = None, title: str | None = None,
             legend: bool = True):
        """Draw the unrolled graph around the action at ``step`` (paper figures 2 and 4).

        Nodes sit at the time they finish (observations at the time they are read); the
        paths that reach the action are drawn strong, the rest faint. Vertical lines mark env
        steps, labelled ``a`` where the agent acts and ``β`` where the default policy does. A
        legend under the axes names every mark drawn (``minirt.plotting.DAG_MARKS``); with
        ``legend=False`` the marks are only labelled, for one legend under a figure of several
        drawings (``minirt.plotting.dag_legend``). Returns the matplotlib axes.
        """
        from .plotting import draw_dag
        return draw_dag(self, ax=ax, step=step, window=window, title=title, legend=legend)

    def edges(self):
        """All edges as ``(source node, target node, depth, kind)``; kind in main, skip,
        residual, recurrent, cell."""
        return [(src, dst, w, kind) for dst, inc in self._edges.items() for src, w, kind in inc]

    def ancestors(self, step: int | None = None) -> set[tuple[int, int]]:
        """Nodes on some path to the action at ``step``."""
        _, tau = self._reference_step(step)
        seen, todo = set(), [(self.num_layers, tau)]
        while todo:
            node = todo.pop()
            if node in seen:
                continue
            seen.add(node)
            if node[0] > 0:
                todo += [src for src, _, _ in self._edges[node]]
        return seen

    def node_time(self, node: tuple[int, int]) -> Fraction:
        j, tau = node
        return tau * self.tick_duration if j == 0 else self.finish_time(j, tau)
