# MuJoCo at small scale (100k agent steps per run; the paper trains 1M).
# Run: python -m minirt sweep configs/mujoco_small.yaml
name: mujoco_small
algo: sac
base:
  total_steps: 100000
  checkpoint_every: 10000
grid:
  env_id: [Hopper-v4, Walker2d-v4]
  variant:
    SAC: {agent: instantaneous}
    three layers: {}
    three layers w/ proj-from-obs: {skip: proj-from-obs}
    three layers w/ proj-from-obs & aug: {skip: proj-from-obs, last_actions: 2}
  delta: ["1", "2"]
  seed: [0, 1, 2]
