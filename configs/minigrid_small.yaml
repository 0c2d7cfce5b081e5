# MiniGrid at small scale (50k agent steps per run; the paper trains 10M): the first of the
# stored results of issue 4. Run: python -m minirt sweep configs/minigrid_small.yaml
name: minigrid_small
algo: ppo
base:
  total_steps: 50000
  checkpoint_every: 10
grid:
  env_id: [MiniGrid-Empty-Random-5x5-v0]
  variant:
    PPO: {agent: instantaneous}
    CNN: {}
    CNN w/ aug: {frames: 4}
    CNN w/ skip: {skip: proj-to-action-res}
    CNN w/ skip & aug: {skip: proj-to-action-res, frames: 4}
  delta: ["1"]
  seed: [0, 1, 2]
