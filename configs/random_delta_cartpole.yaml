# Random execution time on CartPole-v1, the learned counterpart of configs/random_delta_toy.yaml: every tick of
# the pipelined net lasts a random number of env steps (minirt.RandomDelta; the default policy repeats the last
# action meanwhile), with mean 2 and variance 0, 1/2, 1, 2, 3 (the toy sweep's family). N = 3 layers: the
# vanilla MLP, the MLP with the skip to the action, and the instantaneous actor (which only waits). Settings
# of configs/depth_delay_cartpole.yaml (100,352 agent steps, greedy evaluation on 16 episodes); 5 seeds.
# Compute: 75 runs of about 20 s on one core (measured on an AMD EPYC core): about 0.4 core-hours.
# Run: python -m minirt sweep configs/random_delta_cartpole.yaml --max-parallel 2
name: random_delta_cartpole
algo: ppo
base:
  total_steps: 100352
  hidden: 64
  num_envs: 16
  num_minibatches: 4
  learning_rate: 0.001
  checkpoint_every: 10
  eval_episodes: 16
  eval_sampled: true
grid:
  env_id: [CartPole-v1]
  variant:
    MLP N=3: {mlp_layers: 3}
    MLP w/ skip N=3: {mlp_layers: 3, skip: proj-to-action}
    Instantaneous N=3: {mlp_layers: 3, agent: instantaneous}
  delta: ["2", "1:1/4,2:1/2,3:1/4", "1:1/2,3:1/2", "1:2/3,4:1/3", "1:3/4,5:1/4"]
  seed: [0, 1, 2, 3, 4]
