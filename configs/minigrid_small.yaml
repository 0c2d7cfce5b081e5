# MiniGrid at small scale (50k agent steps per run; the paper trains 10M).
# Run: python -m minirt sweep configs/minigrid_small.yaml
# Evaluation at the end: 16 episodes with the greedy action, in the delayed setting, and the same 16
# episodes with actions sampled from the policy (eval_sampled), on evaluation seeds no run of another
# seed shares (the runs of one seed play the same episodes in every variant).
# "w/ aug" stacks the last 4 frames (the paper's MiniGrid augmentation); "w/ exact aug" feeds the agent's
# own last 5 actions into the actor's fully connected layers undelayed (last_actions_input: actor): with
# the 5-layer actor's oldest observation o_(t-5), Proposition 2's (s_(t-5), a_(t-5:t-1)) up to what the
# partial view hides. About 3 to 7 min per run on one core.
name: minigrid_small
algo: ppo
base:
  total_steps: 50000
  checkpoint_every: 10
  eval_episodes: 16
  eval_sampled: true
grid:
  env_id: [MiniGrid-Empty-Random-5x5-v0, MiniGrid-DoorKey-5x5-v0]
  variant:
    PPO: {agent: instantaneous}
    CNN: {}
    CNN w/ aug: {frames: 4}
    CNN w/ skip: {skip: proj-to-action-res}
    CNN w/ skip & aug: {skip: proj-to-action-res, frames: 4}
    CNN w/ exact aug: {last_actions: 5, last_actions_input: actor}
    CNN w/ skip & exact aug: {skip: proj-to-action-res, last_actions: 5, last_actions_input: actor}
  delta: ["1"]
  seed: [0, 1, 2]
