# MiniGrid at small scale (50k agent steps per run; the paper trains 10M).
# Run: python -m minirt sweep configs/minigrid_small.yaml
# Evaluation at the end: 16 episodes with the greedy action, in the delayed setting.
name: minigrid_small
algo: ppo
base:
  total_steps: 50000
  checkpoint_every: 10
  eval_episodes: 16
grid:
  env_id: [MiniGrid-Empty-Random-5x5-v0, MiniGrid-DoorKey-5x5-v0]
  variant:
    PPO: {agent: instantaneous}
    CNN: {}
    CNN w/ aug: {frames: 4}
    CNN w/ skip: {skip: proj-to-action-res}
    CNN w/ skip & aug: {skip: proj-to-action-res, frames: 4}
  delta: ["1"]
  seed: [0, 1, 2]
