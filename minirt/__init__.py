"""minirt: real-time reinforcement learning with pipelined networks.

The public API, as a course assignment imports it::

    import minirt
    net = minirt.PipelinedMLP(obs_dim=11, out_dim=6, num_layers=3, skip="proj-from-obs")
    minirt.audit(net)                      # the delay constraint, checked on the module
    dag = minirt.PipelineDAG(3, skip="proj-from-obs", delta=2)
    env = minirt.make_env("Hopper-v4", delta=2, num_last_actions=2)

Modules: :mod:`minirt.timing` (δ and what follows from it: env repeats, layers per tick,
stages, the constraint floor(k/δ)), :mod:`minirt.nets` (pipelined networks), :mod:`minirt.dag` (the delayed-layer
DAG and its timing model), :mod:`minirt.audit` (the dependence audit), :mod:`minirt.envs`
(delayed environments), :mod:`minirt.regret` (exact regrets), :mod:`minirt.rl` (SAC, PPO),
:mod:`minirt.sweep` (grids of runs), :mod:`minirt.results` and :mod:`minirt.paper` (stored
results beside the paper's), :mod:`minirt.speedup` (inference timing), :mod:`minirt.plotting`
(the book's figure style).
"""

__version__ = "0.1.0"

from .skips import SKIPS, layer_sources
from .nets import PipelinedMLP, PipelinedCNN
from .dag import PipelineDAG, StepTiming, DelayConstraintError
from .audit import AuditReport, audit, measure_paths, observation_lags
from .envs import LastActionObservation, make_env, make_vec_env
from . import regret, timing
from .timing import RandomDelta
from . import plotting

__all__ = [
    "SKIPS", "layer_sources",
    "PipelinedMLP", "PipelinedCNN",
    "PipelineDAG", "StepTiming", "DelayConstraintError",
    "audit", "observation_lags", "measure_paths", "AuditReport",
    "make_env", "make_vec_env", "LastActionObservation",
    "RandomDelta", "regret", "plotting", "timing", "__version__",
]
