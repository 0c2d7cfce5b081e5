# Depth and delay on a toy whose exact regrets are known: PPO on minirt/StickyGuessing-v0 (3 states, stay
# with probability 0.8, else jump uniformly; reward 1 for naming the current state; 2000-step episodes),
# for N = 1, 2, 3, 4, 6 layers and delta = 1/2, 1, 2, 3: the vanilla pipelined MLP, the MLP with the
# skip to the action (proj-to-action), and the instantaneous actor (N = 3) as the ceiling.
# 60k agent steps per run, 5 seeds; evaluated at the end on 8 episodes with the greedy action and the
# same 8 with sampled actions. The chapter compares each run's greedy return per step with the exact
# best memoryless gain on the freshest input (minirt.regret.random_delay_gain of age_distribution).
# Compute: 200 runs of about 20 s on one core (4 s of it the evaluation): about 1.1 core-hours.
# Run: python -m minirt sweep configs/depth_delay_toy.yaml --max-parallel 2
name: depth_delay_toy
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
    MLP N=1: {mlp_layers: 1}
    MLP N=2: {mlp_layers: 2}
    MLP N=3: {mlp_layers: 3}
    MLP N=4: {mlp_layers: 4}
    MLP N=6: {mlp_layers: 6}
    MLP w/ skip N=2: {mlp_layers: 2, skip: proj-to-action}
    MLP w/ skip N=3: {mlp_layers: 3, skip: proj-to-action}
    MLP w/ skip N=4: {mlp_layers: 4, skip: proj-to-action}
    MLP w/ skip N=6: {mlp_layers: 6, skip: proj-to-action}
    Instantaneous N=3: {mlp_layers: 3, agent: instantaneous}
  delta: ["1/2", "1", "2", "3"]
  seed: [0, 1, 2, 3, 4]
