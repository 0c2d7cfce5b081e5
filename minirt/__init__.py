"""minirt: real-time reinforcement learning with pipelined networks."""
__version__ = "0.1.0"
from .skips import SKIPS, layer_sources
from .nets import PipelinedMLP, PipelinedCNN
from .dag import PipelineDAG, DelayConstraintError
from .audit import audit, observation_lags, measure_paths, AuditReport
from .envs import make_env, make_vec_env, LastActionObservation, delta_layers_per_tick
