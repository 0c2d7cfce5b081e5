# Where the last actions go, on Hopper at the scale of mujoco_small.yaml (15k agent steps, learning from
# step 5000, the same seeds): the same 2 last actions appended to the observation ("& aug", as the paper's
# SAC code does: a pipelined actor then receives them as late as the observation) or fed into the actor's
# layers undelayed ("& exact aug": a_(t-1), a_(t-2), last_actions_input: actor), at delta = 1 and 2.
# Evaluation every 5k steps: 8 episodes with the mean action, in the delayed setting, on evaluation
# seeds that no run of another seed shares. About 4 to 8 min per run on one core.
# Run: python -m minirt sweep configs/mujoco_aug_small.yaml
name: mujoco_aug_small
algo: sac
base:
  total_steps: 15000
  learning_starts: 5000
  checkpoint_every: 5000
  eval_every: 5000
  eval_episodes: 8
  skip: proj-from-obs
  last_actions: 2
grid:
  env_id: [Hopper-v4]
  variant:
    three layers w/ proj-from-obs & aug: {last_actions_input: observation}
    three layers w/ proj-from-obs & exact aug: {last_actions_input: actor}
  delta: ["1", "2"]
  seed: [0, 1, 2]
