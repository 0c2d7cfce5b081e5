"""minirt: real-time reinforcement learning with pipelined networks.

The public API, as a course assignment imports it::

    import minirt
    net = minirt.PipelinedMLP(obs_dim=11, out_dim=6, num_layers=3, skip="proj-from-obs")
    minirt.audit(net)                      # the delay constraint, checked on the module
    dag = minirt.PipelineDAG(3, skip="proj-from-obs", delta=2)
    timing = minirt.Timing.pipelined(2, num_layers=3)   # δ = 2: one layer a tick, a tick 2 env steps
    env = minirt.make_env("Hopper-v4", repeats=timing.env_repeats, num_last_actions=2)

Modules: :mod:`minirt.timing` (δ and what follows from it: env repeats, layers per tick,
stages, the constraint floor(k/δ)), :mod:`minirt.nets` (pipelined networks), :mod:`minirt.dag` (the delayed-layer
DAG and its timing model), :mod:`minirt.audit` (the dependence audit), :mod:`minirt.envs`
(delayed environments), :mod:`minirt.regret` (exact regrets), :mod:`minirt.rl` (SAC, PPO),
:mod:`minirt.runs` (a run's folder: its files, checkpoints, lock), :mod:`minirt.sweep` (grids of runs),
:mod:`minirt.results` and :mod:`minirt.paper` (stored
results beside the paper's), :mod:`minirt.speedup` (inference timing), :mod:`minirt.plotting`
(the book's figure style).
"""

__version__ = "0.1.0"

import importlib as _importlib
import sys as _sys
import types as _types

# The public names and the submodule each lives in. They are imported when first used (PEP 562), so
# that ``import minirt.regret`` or ``minirt.dag`` costs numpy, not torch, gymnasium and matplotlib.
_EXPORTS = {
    "SKIPS": "skips", "layer_sources": "skips",
    "PipelinedMLP": "nets", "PipelinedCNN": "nets",
    "PipelineDAG": "dag", "StepTiming": "dag", "DelayConstraintError": "dag",
    "audit": "audit", "observation_lags": "audit", "measure_paths": "audit", "AuditReport": "audit",
    "make_env": "envs", "make_vec_env": "envs", "LastActionObservation": "envs",
    "RandomDelta": "timing",
    "Timing": "timing",
}
_SUBMODULES = ("audit", "bench", "checks", "compare", "dag", "envs", "nets", "paper", "plotting", "provenance", "regret",
               "results", "rl", "runs", "skips", "speedup", "sweep", "timing")

__all__ = [*_EXPORTS, "regret", "plotting", "timing", "__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(_importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = _importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # imported once: later reads find it without this function
    return value


def __dir__():
    return sorted({*globals(), *_EXPORTS, *_SUBMODULES})


class _Package(_types.ModuleType):
    """The package's own module type. Loading the submodule ``minirt.audit`` sets the package's ``audit``
    to that module, where ``minirt.audit`` is the function of the same name (as the eager imports had it):
    that one attribute keeps the function."""

    def __setattr__(self, name, value):
        if name in _EXPORTS and isinstance(value, _types.ModuleType) and value.__name__ == f"{__name__}.{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
