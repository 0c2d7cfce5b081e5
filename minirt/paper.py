"""The paper's published results, to be shown beside minirt's small-scale ones.

Copied from the tables of "Handling Delay in Real-Time Reinforcement Learning"
(ICLR 2025; LaTeX source labels in ``source``): mean and standard error over ``n_seeds`` seeds,
at the paper's scale (``scale``). The seed counts are the tables' captions: 3 everywhere but
tables 8 and 9 (``table:mujoco_mean``, ``table:mujoco_mean2``, its continuation), whose agents
without augmentation (two layers, three layers, w/ proj-from-obs) have 10. Tables: ``minigrid`` is
the paper's table 11, ``minatari`` table 10, ``mujoco_mean`` table 8 (delta 1 and 2),
``mujoco_mean2`` table 9 (delta 3 and 4), ``mujoco-sticky`` table 6 (appendices);
:data:`SKIP_ABLATION` is table 1 (section 5.2). Every row of those tables that a stored sweep
(``configs/*.yaml`` with ``results/<name>.csv``) runs is kept, and only those (a test checks both).
Variant names are those of the sweep files. At delta = 2 and 3 the SAC rows are the paper's
"SAC-repeat-2" and "SAC-repeat-3" (each action repeated), which is what minirt's instantaneous agent
does at that delta; the paper has no SAC-repeat-4, and it normalises by SAC without delay (delta 1)
at every delta. Table 10's "CNN w/ skip & aug" is the public code's PPO with
``add_last_action``: the previous action fed into the actor's fully connected layers, undelayed, which
is minirt's ``last_actions_input="actor"`` with one action; its rows are kept under minirt's name for
that variant, "CNN w/ skip & exact aug", and its "CNN w/ skip & aug & lstm" under
"CNN w/ skip & exact aug & lstm" (minirt's "& aug" appends the action to the observation,
which the paper's MinAtar runs did not do). MuJoCo's "& aug" rows are what their name says: the
public code's SAC appends the last actions to the observation. MuJoCo rows are the evaluation
return of the mean action (table 8's caption); MinAtar and MiniGrid rows are average returns.
"""

from __future__ import annotations

import csv
import io

_TABLE = """source,env_id,variant,delta,mean,se,scale,n_seeds
table:minigrid,MiniGrid-Empty-Random-5x5-v0,PPO,1,0.963,0.0013,10M states,3
table:minigrid,MiniGrid-Empty-Random-5x5-v0,CNN,1,0.812,0.0137,10M states,3
table:minigrid,MiniGrid-Empty-Random-5x5-v0,CNN w/ aug,1,0.894,0.0036,10M states,3
table:minigrid,MiniGrid-Empty-Random-5x5-v0,CNN w/ skip,1,0.924,0.0025,10M states,3
table:minigrid,MiniGrid-Empty-Random-5x5-v0,CNN w/ skip & aug,1,0.932,0.0031,10M states,3
table:minigrid,MiniGrid-Empty-Random-5x5-v0,LSTM,1,0.922,0.0038,10M states,3
table:minigrid,MiniGrid-Empty-Random-5x5-v0,CNN w/ skip & lstm,1,0.926,0.0055,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,PPO,1,0.961,0.0015,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,CNN,1,0.613,0.0053,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,CNN w/ aug,1,0.859,0.0064,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,CNN w/ skip,1,0.930,0.0020,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,CNN w/ skip & aug,1,0.922,0.0047,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,LSTM,1,0.904,0.0074,10M states,3
table:minigrid,MiniGrid-DoorKey-5x5-v0,CNN w/ skip & lstm,1,0.920,0.0097,10M states,3
table:minatari,MinAtar/Breakout-v0,PPO,1,20.81,0.15,10M samples,3
table:minatari,MinAtar/Breakout-v0,CNN,1,7.92,0.84,10M samples,3
table:minatari,MinAtar/Breakout-v0,CNN w/ skip,1,14.46,1.81,10M samples,3
table:minatari,MinAtar/Breakout-v0,CNN w/ skip & exact aug,1,16.96,0.58,10M samples,3
table:minatari,MinAtar/Breakout-v0,Sequential CNN w/ aug,1,0.79,0.06,10M samples,3
table:minatari,MinAtar/Freeway-v0,PPO,1,64.68,0.93,10M samples,3
table:minatari,MinAtar/Freeway-v0,CNN,1,28.865,4.31,10M samples,3
table:minatari,MinAtar/Freeway-v0,CNN w/ skip,1,52.11,2.43,10M samples,3
table:minatari,MinAtar/Freeway-v0,CNN w/ skip & exact aug,1,50.79,2.06,10M samples,3
table:minatari,MinAtar/Freeway-v0,Sequential CNN w/ aug,1,28.68,0.18,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,PPO,1,297.49,69.86,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,CNN,1,35.39,1.52,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,CNN w/ skip,1,69.80,1.42,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,CNN w/ skip & exact aug,1,73.58,3.72,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,Sequential CNN w/ aug,1,14.29,0.93,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,LSTM,1,34.31,1.26,10M samples,3
table:minatari,MinAtar/SpaceInvaders-v0,CNN w/ skip & exact aug & lstm,1,52.37,1.41,10M samples,3
table:mujoco_mean,Hopper-v4,SAC,1,2672,463,1M states,3
table:mujoco_mean,Hopper-v4,three layers,1,3115,173,1M states,10
table:mujoco_mean,Hopper-v4,three layers w/ proj-from-obs,1,3187,195,1M states,10
table:mujoco_mean,Hopper-v4,three layers w/ proj-from-obs & aug,1,3499,30,1M states,3
table:mujoco-sticky,Hopper-v4,SAC,2,3520,140,1M states,3
table:mujoco_mean,Hopper-v4,three layers,2,2538,281,1M states,10
table:mujoco_mean,Hopper-v4,three layers w/ proj-from-obs,2,3569,63,1M states,10
table:mujoco_mean,Hopper-v4,three layers w/ proj-from-obs & aug,2,3665,9,1M states,3
table:mujoco-sticky,Hopper-v4,SAC,3,3517,94,1M states,3
table:mujoco_mean2,Hopper-v4,three layers,3,1171,79,1M states,10
table:mujoco_mean2,Hopper-v4,three layers w/ proj-from-obs,3,3505,43,1M states,10
table:mujoco_mean2,Hopper-v4,three layers w/ proj-from-obs & aug,3,3504,90,1M states,3
table:mujoco_mean2,Hopper-v4,two layers,4,1263,91,1M states,10
table:mujoco_mean2,Hopper-v4,three layers,4,1041,21,1M states,10
table:mujoco_mean2,Hopper-v4,three layers w/ proj-from-obs,4,2990,209,1M states,10
table:mujoco_mean2,Hopper-v4,two layers w/ proj-from-obs & aug,4,3215,26,1M states,3
table:mujoco_mean2,Hopper-v4,three layers w/ proj-from-obs & aug,4,3369,53,1M states,3
table:mujoco_mean,Walker2d-v4,SAC,1,4415,227,1M states,3
table:mujoco_mean,Walker2d-v4,three layers,1,4459,176,1M states,10
table:mujoco_mean,Walker2d-v4,three layers w/ proj-from-obs,1,4497,140,1M states,10
table:mujoco_mean,Walker2d-v4,three layers w/ proj-from-obs & aug,1,3561,682,1M states,3
"""


#: The paper's table 1 (``table:skip-ablation-results``), each skip connection's normalised averaged
#: performance per domain, mean and SE over 3 seeds (its caption), with the names of :data:`minirt.skips.SKIPS`;
#: "all" (every forward skip between layers) was run on MuJoCo only. The paper does not say how it
#: averaged the SE over a domain's tasks, nor which MuJoCo and MinAtar tasks and execution times enter.
SKIP_ABLATION = {
    "MuJoCo": {"proj-from-obs": (0.79, 0.04), "proj-to-action": (0.78, 0.04), "proj-to-action-res": (0.77, 0.05),
               "all": (0.75, 0.05)},
    "MinAtar": {"proj-from-obs": (0.45, 0.05), "proj-to-action": (0.46, 0.04), "proj-to-action-res": (0.52, 0.06)},
    "MiniGrid": {"proj-from-obs": (0.91, 0.006), "proj-to-action": (0.95, 0.002), "proj-to-action-res": (0.96, 0.002)},
}
SKIP_ABLATION_SEEDS = 3


#: The public code's pipelined PPO for MinAtar (github.com/avecplezir/realtime-agent at 4f685ed), counted on
#: that code: the parameters of its actor and of its critic, and its optimiser steps per iteration; the
#: chapter prints minirt's beside them, computed (its pipelined PPO set-up differs in size).
PUBLIC_CODE_PPO = {"actor_parameters": 8_515_402, "critic_parameters": 1_653_905, "optimiser_steps_per_iteration": 4}


def paper_results() -> list[dict]:
    """The rows above as dicts (``mean`` and ``se`` as floats, ``delta`` as a string)."""
    rows = list(csv.DictReader(io.StringIO(_TABLE)))
    for row in rows:
        row["mean"], row["se"], row["n_seeds"] = float(row["mean"]), float(row["se"]), int(row["n_seeds"])
    return rows


def paper_result(env_id: str, variant: str, delta: str = "1") -> dict | None:
    """The paper's row for one env, variant and delta, or None if the paper has none."""
    for row in paper_results():
        if (row["env_id"], row["variant"], row["delta"]) == (env_id, variant, str(delta)):
            return row
    return None


ORDERING_CLAIMS = (
    ("skip beats vanilla", "CNN w/ skip", "CNN"),                                        # tables 10, 11
    ("skip beats vanilla", "three layers w/ proj-from-obs", "three layers"),             # tables 8, 9
    ("augmentation helps on top of skip", "CNN w/ skip & aug", "CNN w/ skip"),           # table 11
    ("augmentation helps on top of skip", "CNN w/ skip & exact aug", "CNN w/ skip"),     # table 10 (its "& aug")
    ("augmentation helps on top of skip", "three layers w/ proj-from-obs & aug", "three layers w/ proj-from-obs"),
    # section 5.1 (Performance drop) sets the undelayed agent above its best pipelined one, which on MiniGrid's
    # Empty-Random is "skip & aug" (0.932) or "skip & aug & lstm" (0.933), not "skip" (table 11): the claim here is
    # the narrower one these pairs test, against the skip-connected CNN, stored for every MinAtar and MiniGrid task
    ("undelayed PPO beats the pipelined CNN w/ skip", "PPO", "CNN w/ skip"),             # tables 10, 11
)
"""The orders of two variants that the paper's section 5.1 states (skip connections help, augmentation
helps on top of them, no delayed actor reaches the undelayed one), each ``(claim, the variant it puts
above, the one below)`` by minirt's variant names, for :func:`minirt.compare.claim_table`."""


CLAIM_SOURCES = {
    "skip beats vanilla": "section 5.1, figure 1b; tables 8-11",
    "augmentation helps on top of skip": "section 5.1, figure 1b; tables 8-11",
    "undelayed PPO beats the pipelined CNN w/ skip": "section 5.1, Performance drop; tables 10, 11",
}
"""Where the paper states each claim of :data:`ORDERING_CLAIMS` (its section, and the tables whose rows it orders)."""

DEFAULT_SKIP = {"MuJoCo": "proj-from-obs", "MinAtar": "proj-to-action-res", "MiniGrid": "proj-to-action-res"}
"""The skip connection the paper calls "skip connections" in each domain after its ablation (section 5.2 says
"we adopt proj-from-obs for Mujoco environments and proj-to-action & res for MinAtar and MiniGrid"), the one its
figure 1b and tables 8 to 11 mean by "w/ skip"."""

MUJOCO_ENVS = ("HalfCheetah", "Walker2d", "Ant", "Hopper")


def domain(env_id: str) -> str:
    """``"MuJoCo"``, ``"MinAtar"``, ``"MiniGrid"`` for an env id of the paper's domains, else ``"other"``."""
    if env_id.startswith("MinAtar/"):
        return "MinAtar"
    if env_id.startswith("MiniGrid-"):
        return "MiniGrid"
    return "MuJoCo" if env_id.split("-")[0] in MUJOCO_ENVS else "other"


def default_skip(env_id: str) -> str | None:
    """The paper's default skip for ``env_id``'s domain (:data:`DEFAULT_SKIP`); None outside its domains."""
    return DEFAULT_SKIP.get(domain(env_id))

