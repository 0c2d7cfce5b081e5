# MuJoCo Hopper at delta = 4 (each layer takes 4 env steps), the longest execution time of the paper's
# figure 3, with the depth of the actor varied as in its appendix C: figure 6 (vanilla MLPs; "the optimal
# number of layers without skip connections ... is two") and figure 10 (the skip-connected actor with
# augmentation at delta = 4 on three MuJoCo tasks: two to three layers helps, more layers no significant change).
# The same small scale as configs/mujoco_small.yaml and configs/mujoco_delta3_small.yaml: 15k agent steps
# per run (60k env steps), learning from step 5000, evaluation every 5k steps on 8 episodes with the mean
# action and the same 8 with sampled actions, on evaluation seeds no run of another seed shares (the runs
# of one seed play the same episodes in every variant). "& aug" appends the last 2 actions to the
# observation (as the paper's SAC code does).
# Compute: 24 runs of about 5 min on one core (the delta = 3 runs took 4.8 to 5.5 min each on an AMD EPYC
# core): about 2 core-hours, 1 h with 2 runs at a time.
# Measured: 11 runs one at a time beside a 2-process sweep (60 min), the other 13 two at a time (29 min):
# 89 min in all on the AMD EPYC's 2 cores, 4 to 6.5 min of wall time per run.
# Seeds 3 and 4 were added later (the vanilla rows' standard error over 3 seeds kept most orders
# undecided): 16 more runs, about 1.3 core-hours, 40 min with 2 at a time.
# Measured: 77 min for the 16, 2 at a time, beside another sweep of 2 runs on the same 2 cores.
# Run: python -m minirt sweep configs/hopper_delta4_small.yaml --max-parallel 2
name: hopper_delta4_small
algo: sac
base:
  total_steps: 15000
  learning_starts: 5000
  checkpoint_every: 5000
  eval_every: 5000
  eval_episodes: 8
  eval_sampled: true
grid:
  env_id: [Hopper-v4]
  variant:
    SAC: {agent: instantaneous}
    two layers: {num_layers: 2}
    three layers: {}
    three layers w/ proj-from-obs: {skip: proj-from-obs}
    two layers w/ proj-from-obs & aug: {num_layers: 2, skip: proj-from-obs, last_actions: 2}
    three layers w/ proj-from-obs & aug: {skip: proj-from-obs, last_actions: 2}
    four layers w/ proj-from-obs & aug: {num_layers: 4, skip: proj-from-obs, last_actions: 2}
    six layers w/ proj-from-obs & aug: {num_layers: 6, skip: proj-from-obs, last_actions: 2}
  delta: ["4"]
  seed: [0, 1, 2, 3, 4]
