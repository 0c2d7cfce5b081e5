# MuJoCo Hopper at small scale: 15k agent steps per run (the paper trains 1M), learning from
# step 5000 (the paper: 10k, which would leave most of such a short run without learning).
# About 2 to 5 min per run on one core. Run: python -m minirt sweep configs/mujoco_small.yaml
# Evaluation every 5k steps: 8 episodes with the mean action, in the delayed setting.
# Two augmentations with the same 2 last actions: "& aug" appends them to the observation (the paper's
# SAC code does this), so the pipelined actor gets them as late as the observation; "& exact aug" feeds
# a_(t-1), a_(t-2) into the actor's layers undelayed (last_actions_input: actor).
name: mujoco_small
algo: sac
base:
  total_steps: 15000
  learning_starts: 5000
  checkpoint_every: 5000
  eval_every: 5000
  eval_episodes: 8
grid:
  env_id: [Hopper-v4]
  variant:
    SAC: {agent: instantaneous}
    three layers: {}
    three layers w/ proj-from-obs: {skip: proj-from-obs}
    three layers w/ proj-from-obs & aug: {skip: proj-from-obs, last_actions: 2}
    three layers w/ proj-from-obs & exact aug: {skip: proj-from-obs, last_actions: 2, last_actions_input: actor}
  delta: ["1", "2"]
  seed: [0, 1, 2]
