# Does SAC learn the same in bf16? Hopper at the scale of mujoco_small.yaml (15k agent steps,
# learning from step 5000), one of its variants at delta = 1, in float32 and in bf16 autocast
# (precision: bf16), six seeds each. The float32 runs of seeds 0-2 repeat mujoco_small's runs of
# that variant.
# About 2 to 5 min per run on one core. Run: python -m minirt sweep configs/mujoco_bf16_small.yaml
name: mujoco_bf16_small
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
    three layers w/ proj-from-obs & aug: {}
    three layers w/ proj-from-obs & aug, bf16: {precision: bf16}
  delta: ["1"]
  seed: [0, 1, 2, 3, 4, 5]
