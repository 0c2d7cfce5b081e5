# Random execution time on the toy of depth_delay_toy.yaml (minirt/StickyGuessing-v0): every tick of the
# pipelined net lasts a random number of env steps (minirt.RandomDelta; the default policy repeats the last
# action meanwhile), with mean 2 and variance 0, 1/2, 1, 2, 3. The paper assumes delta fixed (its section 6).
# N = 3 layers: the vanilla MLP, the MLP with the skip to the action, and the instantaneous actor (which
# only waits). Same settings as depth_delay_toy.yaml; 5 seeds.
# Compute: 75 runs of about 15 s on one core: about 0.3 core-hours.
# Run: python -m minirt sweep configs/random_delta_toy.yaml --max-parallel 2
name: random_delta_toy
algo: ppo
base:
  total_steps: 60000
  num_envs: 8
  num_steps: 64
  num_minibatches: 4
  update_epochs: 4
  hidden: 32
  learning_rate: 0.001
  gamma: 0.9
  checkpoint_every: 40
  eval_episodes: 8
  eval_sampled: true
grid:
  env_id: [minirt/StickyGuessing-v0]
  variant:
    MLP N=3: {mlp_layers: 3}
    MLP w/ skip N=3: {mlp_layers: 3, skip: proj-to-action}
    Instantaneous N=3: {mlp_layers: 3, agent: instantaneous}
  delta: ["2", "1:1/4,2:1/2,3:1/4", "1:1/2,3:1/2", "1:2/3,4:1/3", "1:3/4,5:1/4"]
  seed: [0, 1, 2, 3, 4]
