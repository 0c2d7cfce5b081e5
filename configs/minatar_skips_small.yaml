# The paper's table 1 (which skip connection) on one MinAtar game, SpaceInvaders-v0, at small scale: the
# undelayed PPO (for the normalisation), the vanilla CNN and the CNN with each of the three skips the paper
# tried on MinAtar (proj-from-obs, proj-to-action, proj-to-action-res, its default, "CNN w/ skip") and with the
# fourth, all (every forward skip between layers), which its table 1 ran on MuJoCo only, v0 with
# sticky actions 0.1 (MinAtar's default), delta = 1, float32, 3 seeds (the paper's table 1 uses 3).
# 100,352 agent steps per run (98 updates of 32 envs x 32 steps; the paper trains 10M): the shortest budget
# at which configs/minatar_small.yaml's runs on this game already part (their training returns at 100k steps:
# PPO about 21, CNN about 9, CNN w/ skip about 12; at 50k all are about 8). Evaluation at the end on 16
# episodes with the greedy action and the same 16 with sampled actions, on evaluation seeds no run of
# another seed shares. It does not share runs with minatar_small.yaml, whose runs are bf16 at 500k steps.
# Compute, planned: 15 runs of about 13 min on one core (134 agent steps/s measured on an AMD EPYC core
# for the CNN at fp32): about 3.3 core-hours. The 3 runs of "all", added later: about 42 min each at the 40
# agent steps/s a run of this sweep gave on 2026-12-21 (2 beside each other on the 2 cores), about 2.1
# core-hours; a third of that at the earlier speed.
# Measured (wall_time_s in each run's provenance.json): the 18 runs took 13.4 run-hours in all, 12 to 84 min
# each as the machine's speed varied from day to day, 2 at a time on the 2 cores.
# Run: python -m minirt sweep configs/minatar_skips_small.yaml --max-parallel 2
name: minatar_skips_small
algo: ppo
base:
  total_steps: 100352
  checkpoint_every: 10
  eval_episodes: 16
  eval_sampled: true
grid:
  env_id: [MinAtar/SpaceInvaders-v0]
  variant:
    PPO: {agent: instantaneous}
    CNN: {}
    CNN w/ proj-from-obs: {skip: proj-from-obs}
    CNN w/ proj-to-action: {skip: proj-to-action}
    CNN w/ skip: {skip: proj-to-action-res}
    CNN w/ all: {skip: all}
  delta: ["1"]
  seed: [0, 1, 2]
