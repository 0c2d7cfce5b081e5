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
  through at most floor(k / δ) layers.
"""

from __future__ import annotations

import math
from fractions import Fraction

__all__ = ["as_fraction", "env_repeats", "layers_per_tick", "num_stages", "allowed_layers"]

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
