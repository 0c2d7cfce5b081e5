"""The three agents, behind one small interface, so that PPO and SAC hold no branch on which one runs.

Each wraps the actor network (a :class:`minirt.PipelinedMLP` or :class:`minirt.PipelinedCNN`) and
says how it runs in time:

- :class:`PipelinedAgent` (``agent="pipelined"``): the parallel computation framework, every layer
  one tick (δ env steps), so an action reads delayed observations (the paper's "CNN" and
  "three layers" rows);
- :class:`InstantaneousAgent` (``"instantaneous"``): the same network without delay, all layers on
  the current observation (the paper's plain "PPO" and "SAC" rows);
- :class:`SequentialAgent` (``"sequential"``): layer after layer, one action per N δ env steps, the
  default policy (repeat the last action) in between: a one-stage pipeline (``layers_per_tick=N``)
  on an env that repeats each action N δ times.

The interface: :meth:`~PipelinedAgent.timing` (before the net is built: how the agent realises δ, a
:class:`minirt.timing.Timing` whose env repeats the env takes and whose layers per tick the net is built
with), :meth:`~PipelinedAgent.step` (one tick, acting), :meth:`~PipelinedAgent.unroll` (the outputs
over a ``(T, B)`` sequence, for PPO's update), :meth:`~PipelinedAgent.last_output` (the output at
the end of a replayed sub-trajectory, for SAC), and the two lengths the algorithms derive from the
pipeline (:meth:`~PipelinedAgent.burn_in`, :meth:`~PipelinedAgent.replay_length`).
"""

from __future__ import annotations

import warnings

from ..timing import Timing

__all__ = ["AGENTS", "PipelinedAgent", "InstantaneousAgent", "SequentialAgent", "agent_class"]


class PipelinedAgent:
    """The actor run as a pipeline: at each tick every layer reads the previous tick's latches.

    ``last_actions`` arguments are the agent's own last K actions, ``(B, K * A)`` per tick (``(T, B,
    K * A)`` over a sequence); they are passed on only when the net reads them (``last_action_dim``).
    """

    #: the agent's name, its ``RunConfig.agent``
    name = "pipelined"

    def __init__(self, actor):
        self.actor = actor

    @staticmethod
    def timing(delta, num_layers: int) -> Timing:
        """How this agent runs an actor of ``num_layers`` layers at ``delta`` (an integer, 1/m, or random
        tick lengths ``"1:0.9,2:0.1"``): :meth:`minirt.timing.Timing.pipelined`."""
        return Timing.pipelined(delta, num_layers)

    def _actions(self, last_actions):
        return last_actions if self.actor.last_action_dim else None

    def initial_state(self, batch: int, obs=None) -> dict:
        """The latches at the start (``obs``: fill them with an instantaneous pass, as the paper)."""
        return self.actor.initial_state(batch, obs=obs)

    def step(self, obs, state, reset, last_actions=None):
        """One tick: ``obs (B, ...)``, ``reset (B,)`` -> ``(output (B, out_dim), next state)``."""
        return self.actor(obs, state, reset=reset, last_action=self._actions(last_actions))

    def unroll(self, obs_seq, state, resets, last_actions=None):
        """``obs_seq (T, B, ...)``, ``resets (T, B)`` -> ``(outputs (T, B, out_dim), end state)``."""
        return self.actor.unroll(obs_seq, state, resets=resets, last_actions=self._actions(last_actions))

    def last_output(self, obs_seq, resets, last_actions=None):
        """The output at the last tick of ``obs_seq (L, B, ...)``, from zero latches: ``(B, out_dim)``."""
        state = self.actor.initial_state(obs_seq.shape[1])
        return self.actor.last_output(obs_seq, state, resets=resets, last_actions=self._actions(last_actions))

    @property
    def stages(self) -> int:
        """Ticks from an observation to the action it reaches (ceil(N / m))."""
        return self.actor.num_stages

    def burn_in(self, requested: int) -> int:
        """Ticks at the start of a re-unroll whose outputs read latches the old weights computed, left
        out of PPO's loss: ``requested``, or stages - 1 when it is negative."""
        return self.stages - 1 if requested < 0 else requested

    def replay_length(self, history: int) -> int:
        """Observations a replayed sub-trajectory needs so that the pipeline is full at its end (SAC):
        stages + 1 (the next step's target) + ``history`` more."""
        return self.stages + 1 + history


class SequentialAgent(PipelinedAgent):
    """One action per N δ env steps: all N layers in one tick (a one-stage pipeline), each action from
    the observation at the start of its forward pass, the last action repeated meanwhile."""

    name = "sequential"

    @staticmethod
    def timing(delta, num_layers: int) -> Timing:
        """All ``num_layers`` layers in one tick of N δ env steps: :meth:`minirt.timing.Timing.sequential`."""
        return Timing.sequential(delta, num_layers)


class InstantaneousAgent(PipelinedAgent):
    """No delay: every output is the whole network on the current observation; the latches are
    left as they are."""

    name = "instantaneous"

    def step(self, obs, state, reset, last_actions=None):
        return self.actor.instantaneous(obs), state

    def unroll(self, obs_seq, state, resets, last_actions=None):
        return self.actor.instantaneous(obs_seq.flatten(0, 1)).unflatten(0, obs_seq.shape[:2]), state

    def last_output(self, obs_seq, resets, last_actions=None):
        return self.actor.instantaneous(obs_seq[-1])

    @property
    def stages(self) -> int:
        return 1

    def burn_in(self, requested: int) -> int:
        return 0  # no latch carries anything from the old weights

    def replay_length(self, history: int) -> int:
        return 1  # the current observation is all the actor reads


AGENTS = {cls.name: cls for cls in (PipelinedAgent, InstantaneousAgent, SequentialAgent)}
"""The agent classes by name (``RunConfig.agent``)."""


def agent_class(name: str) -> type[PipelinedAgent]:
    """The class of agent ``name``, one of :data:`AGENTS`."""
    if not isinstance(name, str) or name not in AGENTS:
        raise ValueError(f"agent must be one of {tuple(AGENTS)}; got {name!r}")
    return AGENTS[name]


def __getattr__(name: str):
    if name == "agent_kind":  # its older name
        warnings.warn("minirt.rl.agent.agent_kind is deprecated: use agent_class", DeprecationWarning, stacklevel=2)
        return agent_class
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
