# MuJoCo Hopper at small scale: 15k agent steps per run (the paper trains 1M), learning from
# step 5000 (the paper: 10k, which would leave most of such a short run without learning).
# About 2 to 5 min per run on one core. Run: python -m minirt sweep configs/mujoco_small.yaml
# Evaluation every 5k steps: 8 episodes with the mean action, in the delayed setting, and the same 8
# episodes with actions sampled from the policy (eval_sampled), on evaluation seeds no run of another
# seed shares (the runs of one seed play the same episodes in every variant).
# "& aug" appends the last 2 actions to the observation (as the paper's SAC code does); the exact
# augmentation, undelayed, is compared with it in configs/mujoco_aug_small.yaml.
name: mujoco_small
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
    three layers: {}
    three layers w/ proj-from-obs: {skip: proj-from-obs}
    three layers w/ proj-from-obs & aug: {skip: proj-from-obs, last_actions: 2}
  delta: ["1", "2"]
  seed: [0, 1, 2]
