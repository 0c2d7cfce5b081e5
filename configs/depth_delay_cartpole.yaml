# Depth and delay on a real task: PPO on CartPole-v1 (return at most 500) for N = 1, 2, 3, 4, 6 layers and
# delta = 1/2, 1, 2, 3: the vanilla pipelined MLP, the MLP with the skip to the action (proj-to-action), and
# the instantaneous actor (N = 3) as the ceiling; the same grid as configs/depth_delay_toy.yaml. The
# hyperparameters are chapter 5's live CartPole run's (64 hidden units, 16 envs, learning rate 1e-3).
# 100,352 agent steps per run (196 updates of 16 envs x 32 steps), 5 seeds; evaluated at the end on 16 episodes with the
# greedy action and the same 16 with sampled actions, on evaluation seeds no run of another seed shares.
# CartPole has no tabular model, so the chapter sets each learned return beside the ages that minirt
# computes exactly (regret.age_distribution: the freshest and the deepest path, waiting included).
# Compute: 200 runs of 15 to 25 s on one core (measured on an AMD EPYC core): about 1.2 core-hours.
# Run: python -m minirt sweep configs/depth_delay_cartpole.yaml --max-parallel 2
name: depth_delay_cartpole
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
