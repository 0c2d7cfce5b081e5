"""Time in minirt: δ, the neural execution time, and everything that follows from it.

One layer of the network takes δ environment steps (the paper's section 3). This module is the one
home of that arithmetic; the envs, the nets, the DAG, the audit, the regrets and the training loops
all ask it:

- :func:`as_fraction` reads δ (an int, a ``Fraction``, a string such as ``"3/2"``, or a float);
- a run realises δ in one of two ways: an integer δ repeats each action δ times, so that one tick
  (one layer) spans δ env steps (:func:`env_repeats`); δ = 1/m computes m layers per tick, one tick
  per env step (:func:`layers_per_tick`). Other values (1.5, 0.4) are valid for the DAG and the
  regrets, which keep exact time, but not for a run;
- :func:`num_stages`: how many ticks an observation needs to reach the output, ceil(N / m);
- :func:`allowed_layers`: the delay constraint, an input from k steps back may reach the action
  through at most floor(k / δ) layers;
- :class:`RandomDelta`: a random execution time (the paper assumes δ fixed: its section 6, Limitations):
  each tick lasts a random whole number of env steps, and the lags become distributions;
- :class:`Timing`: all of it for one net, as one frozen value built once (δ, N layers, m layers per
  tick, and what follows: env repeats, stages, the env step of each tick's observation and action).
  A run builds it from its config (:meth:`Timing.pipelined`, :meth:`Timing.sequential`); the env
  takes its :attr:`~Timing.env_repeats`, the net is built for it, and the audit reads the net's.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from fractions import Fraction
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .checks import check_positive_int

__all__ = ["as_fraction", "env_repeats", "layers_per_tick", "num_stages", "allowed_layers", "RandomDelta",
           "random_delta", "tick_lengths", "convolve", "Timing", "MAX_TICK_STEPS", "MAX_LAG_VALUES", "MAX_LAYERS"]

_MAX_DECIMAL_DENOMINATOR = 10**6   # floats with at most 6 decimals are read as written
_MAX_SNAP_DENOMINATOR = 1000       # others must be within rounding of p/q with q <= this


def as_fraction(delta, name: str = "delta") -> Fraction:
    """Read a positive rational, the one parser of δ (and other timings) in minirt.

    Accepted: an int, a ``Fraction``, a string ``"3"``, ``"0.4"`` or ``"2/5"``, or a float. A float
    is read by its shortest decimal (``0.4`` is 2/5, ``2.5`` is 5/2) when that decimal is short;
    one that only rounding keeps from a fraction of small denominator (``1/3`` is
    0.3333333333333333) is read as that fraction, with a warning that says so; any other float is
    refused: pass a ``Fraction`` or a string then.
    """
    delta = _builtin_number(delta)
    if isinstance(delta, bool):
        raise ValueError(f"{name} must be a positive number; got {delta!r}")
    try:
        value = Fraction(repr(delta)) if isinstance(delta, float) else Fraction(delta)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        raise ValueError(f"{name} must be a positive rational number: an int, a Fraction, a float such as 0.4 or "
                         f"1/3, or a string such as '3/2'; got {delta!r}") from None
    if isinstance(delta, float) and value.denominator > _MAX_DECIMAL_DENOMINATOR:
        value = _snap_float(delta, name)
    if value <= 0:
        raise ValueError(f"{name} must be > 0; got {delta!r}")
    return value


def _builtin_number(value):
    """A numpy scalar as the Python number it reads as: an integer as ``int``, a float as the float of
    its shortest decimal at its own precision (``np.float32(0.4)`` is 0.4, not 0.4000000059604645);
    anything else unchanged."""
    module = type(value).__module__ or ""
    if module == "numpy" and not isinstance(value, bool):
        import numpy

        if isinstance(value, numpy.integer):
            return int(value)
        if isinstance(value, numpy.floating):
            return float(str(value))
        if isinstance(value, numpy.bool_):
            return bool(value)
    return value


def _snap_float(x: float, name: str) -> Fraction:
    import warnings

    near = Fraction(x).limit_denominator(_MAX_SNAP_DENOMINATOR)
    if abs(float(near) - x) > 4 * math.ulp(x):
        raise ValueError(f"{name}={x!r} is neither a short decimal nor within rounding of a fraction p/q with "
                         f"q <= {_MAX_SNAP_DENOMINATOR}; pass a Fraction or a string such as '2/7'")
    warnings.warn(f"{name}={x!r} read as {near} (the float is that fraction, rounded)", stacklevel=3)
    return near


def _runnable(delta) -> Fraction:
    d = as_fraction(delta)
    if d.denominator != 1 and d.numerator != 1:
        raise ValueError(f"delta must be a positive integer (the default policy repeats the action) "
                         f"or 1/m for an integer m (run the net with layers_per_tick=m); got {delta!r}")
    return d


def env_repeats(delta) -> int:
    """Env steps per tick for a runnable δ: δ if it is an integer (each action repeated), 1 if δ = 1/m."""
    d = _runnable(delta)
    return d.numerator if d.denominator == 1 else 1


def layers_per_tick(delta) -> int:
    """Layers a net computes per tick for a runnable δ: m for δ = 1/m, 1 for an integer δ."""
    d = _runnable(delta)
    return d.denominator if d.numerator == 1 else 1


def num_stages(num_layers: int, layers_per_tick: int = 1) -> int:
    """Pipeline stages of ``num_layers`` layers run ``layers_per_tick`` at a time: ceil(N / m), the ticks
    an observation takes to reach the output."""
    return -(-num_layers // layers_per_tick)


def allowed_layers(lag: int, delta) -> int:
    """The delay constraint's bound: an input from ``lag`` steps back may reach the action through at
    most ``floor(lag / delta)`` layers (``delta`` an int or a ``Fraction``)."""
    return math.floor(Fraction(lag) / Fraction(delta))


# --------------------------------------------------------------------------- random execution time
MAX_TICK_STEPS = 1000
"""The longest tick a :class:`RandomDelta` may draw, and the most env steps a run holds an action for."""
MAX_LAG_VALUES = 2000
"""The most values a lag distribution may take (exact fractions, and a convolution costs their square)."""


def _probability(value, name: str) -> Fraction:
    value = _builtin_number(value)
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a probability in [0, 1]; got {value!r}")
    try:
        p = Fraction(repr(value)) if isinstance(value, float) else Fraction(value)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        raise ValueError(f"{name} must be a probability in [0, 1]; got {value!r}") from None
    if isinstance(value, float) and p.denominator > _MAX_DECIMAL_DENOMINATOR:
        p = _snap_float(value, name)
    if not 0 <= p <= 1:
        raise ValueError(f"{name} must be a probability in [0, 1]; got {value!r}")
    return p


def _integer_weights(dist: Mapping[int, Fraction]):
    """``dist`` as ``(lowest value, integer weights of lowest .. highest, common denominator)``."""
    lo, hi = min(dist), max(dist)
    denominator = math.lcm(*(Fraction(p).denominator for p in dist.values()))
    weights = np.zeros(hi - lo + 1, dtype=object)  # Python integers: exact, and no gcd at every step
    for k, p in dist.items():
        weights[k - lo] = int(Fraction(p) * denominator)
    return lo, weights, denominator


def _from_integer_weights(lo: int, weights, denominator: int) -> dict[int, Fraction]:
    return {lo + i: Fraction(int(w), denominator) for i, w in enumerate(weights) if w}


def convolve(a: Mapping[int, Fraction], b: Mapping[int, Fraction]) -> dict[int, Fraction]:
    """The distribution of X + Y for independent X ~ ``a`` and Y ~ ``b`` (value -> probability), exactly."""
    lo_a, wa, qa = _integer_weights(a)
    lo_b, wb, qb = _integer_weights(b)
    return _from_integer_weights(lo_a + lo_b, np.convolve(wa, wb), qa * qb)


class RandomDelta:
    """A random neural execution time: every tick of a pipelined net (each layer computing once, all
    layers at the same time) lasts D env steps, D drawn independently for each tick from ``probs``.

    ``RandomDelta({1: 0.9, 2: 0.1})`` is a net that misses its tick one time in ten; ``{2: 1}`` is
    the fixed δ = 2. Where a tick lasts D > 1 steps, no new action arrives at D - 1 of them and the
    default policy repeats the last action (the paper's section 3.1 for a fixed δ). Probabilities
    are kept exact (floats are read by their decimals, as :func:`as_fraction` reads δ).

    What follows, exactly, for an input that reaches the action through a path spanning k ticks
    (k = N for a vanilla N-layer net, 1 for its skip to the action):

    - :meth:`lag`: its lag where the action is applied, the sum of k independent ticks;
    - :meth:`hold`: how long that action has been in force at a random env step (the backward
      recurrence time of the ticks, P(A = a) = P(D > a) / E[D]; a long tick is more likely to
      cover a given step, so this is not the hold of a typical tick);
    - :meth:`age`: the age of the information behind the action in force at a random env step,
      lag + hold (independent: the step falls in the tick after the k the path spans).

    Args:
        probs: tick length in env steps (an integer >= 1) -> probability; they sum to 1.
    """

    def __init__(self, probs: Mapping[int, float]):
        if isinstance(probs, RandomDelta):
            probs = probs.probs
        if not isinstance(probs, Mapping) or not probs:
            raise ValueError(f"probs must be a non-empty mapping of tick lengths (integers >= 1) to probabilities, "
                             f"e.g. {{1: 0.9, 2: 0.1}}; got {probs!r}")
        clean = {}
        for steps, p in probs.items():
            if isinstance(steps, bool) or not isinstance(steps, numbers.Integral) or not 1 <= steps <= MAX_TICK_STEPS:
                raise ValueError(f"probs' tick lengths must be integers in 1..{MAX_TICK_STEPS} (env steps); got "
                                 f"{steps!r}")
            if int(steps) in clean:
                raise ValueError(f"probs names the tick length {int(steps)} twice")
            p = _probability(p, f"probs[{steps}]")
            if p:
                clean[int(steps)] = p
        total = sum(clean.values())
        if total != 1:
            raise ValueError(f"probs must sum to 1; they sum to {total} ({float(total):.6g})")
        # read-only: a Timing holding this value is frozen, and hashes by it
        object.__setattr__(self, "probs", MappingProxyType(dict(sorted(clean.items()))))

    def __setattr__(self, name, value):
        raise AttributeError(f"a RandomDelta is immutable; make a new one instead of setting {name!r}")

    def __reduce__(self):  # the read-only mapping does not pickle; its dict does
        return RandomDelta, (dict(self.probs),)

    @classmethod
    def parse(cls, text: str) -> "RandomDelta":
        """``"1:0.9,2:0.1"`` (tick length: probability, comma separated) as a :class:`RandomDelta`."""
        try:
            pairs = [item.split(":") for item in str(text).replace(" ", "").split(",")]
            probs = {int(steps): Fraction(p) for steps, p in pairs}
        except (ValueError, ZeroDivisionError):
            raise ValueError(f"a random delta is written 'steps:probability,...', e.g. '1:0.9,2:0.1'; got "
                             f"{text!r}") from None
        if len(probs) != len(pairs):
            raise ValueError(f"a random delta names each tick length once; got {text!r}")
        return cls(probs)

    def __repr__(self) -> str:
        return "RandomDelta({" + ", ".join(f"{k}: {p}" for k, p in self.probs.items()) + "})"

    def __eq__(self, other) -> bool:
        return isinstance(other, RandomDelta) and self.probs == other.probs

    def __hash__(self) -> int:
        return hash(tuple(self.probs.items()))

    @property
    def mean(self) -> Fraction:
        """E[D], env steps per tick."""
        return sum(k * p for k, p in self.probs.items())

    @property
    def variance(self) -> Fraction:
        """Var[D], in env steps squared."""
        return sum(k * k * p for k, p in self.probs.items()) - self.mean ** 2

    @property
    def fixed(self) -> bool:
        """Whether every tick lasts the same number of steps (a fixed integer δ)."""
        return len(self.probs) == 1

    def lag(self, ticks: int) -> dict[int, Fraction]:
        """Distribution of the lag, in env steps, of an input whose path to the action spans ``ticks``
        ticks, where that action is applied: the sum of ``ticks`` independent tick lengths."""
        if isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 0:
            raise ValueError(f"ticks must be an integer >= 0; got {ticks!r}")
        values = ticks * (max(self.probs) - min(self.probs)) + 1  # at most this many lags
        if values > MAX_LAG_VALUES:
            raise ValueError(f"ticks={ticks} of {min(self.probs)} to {max(self.probs)} steps: the lag takes up to "
                             f"{values:,} values, more than the {MAX_LAG_VALUES:,} computed exactly here")
        lo, power, denominator = _integer_weights(self.probs)
        out, n = np.ones(1, dtype=object), ticks
        while n:  # square and multiply: log2(ticks) convolutions of integer weights
            if n & 1:
                out = np.convolve(out, power)
            n >>= 1
            if n:
                power = np.convolve(power, power)
        return _from_integer_weights(lo * ticks, out, denominator ** ticks)

    def hold(self) -> dict[int, Fraction]:
        """Distribution of how many steps ago the action in force at a random env step was applied:
        P(A = a) = P(D > a) / E[D], a = 0 .. max D - 1."""
        mean = self.mean
        return {a: sum(p for k, p in self.probs.items() if k > a) / mean for a in range(max(self.probs))}

    def age(self, ticks: int) -> dict[int, Fraction]:
        """Distribution of the age of the information behind the action in force at a random env step,
        for an input whose path spans ``ticks`` ticks: :meth:`lag` + :meth:`hold`."""
        return convolve(self.lag(ticks), self.hold())

    def sample(self, rng, size=None):
        """Tick lengths drawn with ``rng`` (a ``numpy.random.Generator``)."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator (numpy.random.default_rng(seed)); got {rng!r}")
        values = list(self.probs)
        weights = [float(p) for p in self.probs.values()]
        return rng.choice(values, size=size, p=weights)


def random_delta(delta) -> RandomDelta | None:
    """``delta`` as a :class:`RandomDelta` when it is one: a ``RandomDelta``, a mapping of tick lengths
    to probabilities, or a string ``"steps:probability,..."`` (a run's ``delta`` setting, e.g.
    ``"1:0.9,2:0.1"``); None for a fixed delta (an int, a fraction, ``"2"``, ``"1/2"``)."""
    if isinstance(delta, RandomDelta):
        return delta
    if isinstance(delta, Mapping):
        return RandomDelta(delta)
    if isinstance(delta, str) and ":" in delta:
        return RandomDelta.parse(delta)
    return None


def tick_lengths(delta) -> RandomDelta:
    """How long a tick lasts when a run realises ``delta``, as a :class:`RandomDelta`: an integer
    delta lasts delta steps (``{delta: 1}``), delta = 1/m one step (m layers share it), a random
    delta its own distribution."""
    return Timing.pipelined(delta, 1).tick_lengths


# --------------------------------------------------------------------------- one net's timing
MAX_LAYERS = 10_000
"""The most layers (and layers per tick) a :class:`Timing` describes."""


def _tick(value) -> int:
    """A tick's number: an integer (negative ticks, before the first, are where the arithmetic needs them)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"tick must be an integer; got {value!r}")
    return int(value)


def _time(name: str, value) -> Fraction:
    """A time in env steps (a lag, an age): an int or a Fraction >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Rational) or value < 0:
        raise ValueError(f"{name} must be a whole or fractional number of env steps >= 0; got {value!r}")
    return Fraction(value)


@dataclass(frozen=True)
class Timing:
    """How a net of ``num_layers`` layers runs in time: one frozen value, built once, that the env, the
    net and the audit all read.

    A tick is one step of the pipeline: every macro layer of ``layers_per_tick`` consecutive layers
    computes once, all at the same time, each layer taking ``delta`` env steps (the paper's section
    3). A tick thus lasts ``layers_per_tick * delta`` env steps (:attr:`tick_steps`), and an
    observation takes :attr:`stages` ticks to reach the action.

    Build it for a run with :meth:`pipelined` (every layer its own tick at an integer δ, m layers a
    tick at δ = 1/m, or random tick lengths) or :meth:`sequential` (all N layers in one tick, one
    action per N δ env steps). The constructor itself takes any positive δ and m, as the DAG and
    the audit do (δ = 3/2 keeps exact time there, though no env can repeat an action 1.5 times).

    Args:
        delta: δ, env steps per layer: anything :func:`as_fraction` reads, or random tick lengths
            (a :class:`RandomDelta`, a mapping such as ``{1: 0.9, 2: 0.1}``, or the string
            ``"1:0.9,2:0.1"``; one layer per tick then). Stored as a ``Fraction`` or a
            :class:`RandomDelta`.
        num_layers: N, weight layers from observation to action.
        layers_per_tick: m, layers computed in one tick.

    >>> t = Timing.pipelined("1/2", 3)
    >>> t.layers_per_tick, t.env_repeats, t.stages
    (2, 1, 2)
    >>> Timing.sequential(2, 5).env_repeats
    10
    """

    delta: Fraction | RandomDelta
    num_layers: int
    layers_per_tick: int = 1

    def __post_init__(self):
        rd = random_delta(self.delta)
        object.__setattr__(self, "delta", rd if rd is not None else as_fraction(self.delta))
        for name in ("num_layers", "layers_per_tick"):  # numpy ints stored as int
            object.__setattr__(self, name, check_positive_int(name, getattr(self, name), maximum=MAX_LAYERS))
        if rd is not None and self.layers_per_tick != 1:
            raise ValueError(f"a random delta runs one layer per tick; got layers_per_tick={self.layers_per_tick}")

    @classmethod
    def pipelined(cls, delta, num_layers: int) -> "Timing":
        """Every layer its own tick, each action from the net's latches: at an integer δ one layer per
        tick, the env repeating each action δ times; at δ = 1/m, m layers per tick, one tick per env
        step; at a random δ one layer per tick of random length. Any other δ: ``ValueError``."""
        rd = random_delta(delta)
        if rd is None:
            d = as_fraction(delta)  # once: a float that only rounds to a fraction warns once
            timing = cls(d, num_layers, layers_per_tick(d))
        else:
            timing = cls(rd, num_layers)
        timing.env_repeats  # a tick an env can realise
        return timing

    @classmethod
    def sequential(cls, delta, num_layers: int) -> "Timing":
        """Layer after layer: all N layers in one tick of N δ env steps, the env repeating each action N δ
        times (the default policy in between). Needs a fixed integer δ."""
        if random_delta(delta) is not None:
            raise ValueError("the sequential agent needs a fixed integer delta, not a random one")
        d = as_fraction(delta)
        if d.denominator != 1:
            raise ValueError(f"the sequential agent needs an integer delta; got {delta!r}")
        timing = cls(d, num_layers, check_positive_int("num_layers", num_layers, maximum=MAX_LAYERS))
        timing.env_repeats  # a tick an env can realise
        return timing

    @property
    def random(self) -> bool:
        """Whether tick lengths are drawn at random (:class:`RandomDelta`; one of a single length, such as
        ``{2: 1}``, is still drawn per tick by the env, and is not equal to the fixed ``delta=2``)."""
        return isinstance(self.delta, RandomDelta)

    def _fixed(self, what: str) -> Fraction:
        if self.random:
            raise ValueError(f"{what} of a random delta ({self.delta!r}) is a distribution: see tick_lengths")
        return self.delta

    @property
    def tick_steps(self) -> Fraction:
        """Env steps one tick lasts, ``layers_per_tick * delta`` (a fixed δ only)."""
        return self.layers_per_tick * self._fixed("the length of a tick")

    @property
    def env_repeats(self) -> int | RandomDelta:
        """How many env steps the env holds each action for. That is the tick's length when it is a whole
        number of steps, at most :data:`minirt.timing.MAX_TICK_STEPS`, or the :class:`RandomDelta` itself for random
        ticks (drawn per tick). A ``ValueError`` where no env can realise the tick (it lasts a fraction
        of a step, or 1.5 steps, or longer than that limit)."""
        if self.random:
            return self.delta
        tick = self.tick_steps
        if tick.denominator != 1:
            raise ValueError(f"a tick of {self.layers_per_tick} layer(s) at delta={self.delta} lasts {tick} env "
                             "steps, which no env can repeat an action for: a run needs a whole number of steps "
                             "(an integer delta, or delta = 1/m with m layers per tick)")
        if tick > MAX_TICK_STEPS:
            raise ValueError(f"a tick of {self.layers_per_tick} layer(s) at delta={self.delta} lasts {tick} env steps, "
                             f"more than the {MAX_TICK_STEPS} a run repeats an action for")
        return tick.numerator

    @property
    def tick_lengths(self) -> RandomDelta:
        """How long a tick lasts, in env steps, as a distribution (``{env_repeats: 1}`` for a fixed δ)."""
        repeats = self.env_repeats
        return repeats if isinstance(repeats, RandomDelta) else RandomDelta({repeats: 1})

    @property
    def stages(self) -> int:
        """Ticks an observation takes to reach the output, ceil(N / m) (:func:`num_stages`)."""
        return num_stages(self.num_layers, self.layers_per_tick)

    @property
    def stage_of(self) -> tuple[int, ...]:
        """``stage_of[j]``: the macro layer (stage) that layer j computes in, 1 .. :attr:`stages`; the input
        is layer 0, stage 0."""
        m = self.layers_per_tick
        return tuple([0] + [(j - 1) // m + 1 for j in range(1, self.num_layers + 1)])

    def allowed_layers(self, lag: int) -> int:
        """The delay constraint: an input ``lag`` env steps old may reach the action through at most
        floor(lag / δ) layers (:func:`allowed_layers`; a fixed δ only; ``lag`` an int or a ``Fraction`` >= 0)."""
        return allowed_layers(_time("lag", lag), self._fixed("the delay constraint"))

    def observation_time(self, tick: int) -> int:
        """The env step whose observation the net reads at the start of ``tick`` (0, 1, ...):
        floor(tick × tick_steps) (the timing model of :class:`minirt.PipelineDAG`)."""
        return math.floor(_tick(tick) * self.tick_steps)

    def finish_time(self, layer: int, tick: int) -> Fraction:
        """Env time (a fraction of steps) at which ``layer`` (1 .. N) finishes its computation of ``tick``:
        tick × tick_steps + r δ, r the layer's place in its macro layer (1 .. m)."""
        layer = check_positive_int("layer", layer, maximum=self.num_layers)
        tick = _tick(tick)
        position = (layer - 1) % self.layers_per_tick + 1
        return tick * self.tick_steps + position * self._fixed("the time of a layer")

    def action_step(self, tick: int) -> int:
        """The env step whose action the output of ``tick`` is: the step in which the output layer
        finishes, ceil(:meth:`finish_time` of layer N)."""
        return math.ceil(self.finish_time(self.num_layers, tick))
