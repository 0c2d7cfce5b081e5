# MuJoCo Walker2d at small scale, delta = 1: the second MuJoCo environment of the experiments,
# same settings as configs/mujoco_small.yaml (15k agent steps; the paper trains 1M).
# Run: python -m minirt sweep configs/mujoco_walker_small.yaml
name: mujoco_walker_small
algo: sac
base:
  total_steps: 15000
  learning_starts: 5000
  checkpoint_every: 5000
  eval_every: 5000
  eval_episodes: 8
grid:
  env_id: [Walker2d-v4]
  variant:
    SAC: {agent: instantaneous}
    three layers: {}
    three layers w/ proj-from-obs: {skip: proj-from-obs}
    three layers w/ proj-from-obs & aug: {skip: proj-from-obs, last_actions: 2}
  delta: ["1"]
  seed: [0, 1, 2]
