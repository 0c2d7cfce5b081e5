# The paper's table 1 (which skip connection) on MiniGrid, at small scale: the skip variants that
# configs/minigrid_small.yaml does not hold (proj-from-obs, proj-to-action, and all: every forward skip
# between layers, which the paper's table 1 ran on MuJoCo only), with its settings and seeds, so that its rows
# PPO (undelayed), CNN and CNN w/ skip (proj-to-action-res) complete the comparison: 50k agent steps per run,
# delta = 1, 3 seeds (the paper's table 1 uses 3), evaluation at the end on 16 episodes with the greedy action
# and the same 16 with sampled actions, on evaluation seeds no run of another seed shares.
# Compute: 12 runs of proj-from-obs and proj-to-action of about 4 to 6 min on one core (measured on an AMD EPYC
# core): about 1 core-hour. Planned for the 6 runs of "all", added later: about 19 min each at the 45 agent
# steps/s that the same core gave a CNN with skip all on 2026-12-21 (2 iterations of Empty-Random, alone),
# about 1.9 core-hours; a third of that at the speed of the earlier runs.
# Measured for the 6 runs of "all" (2026-12-21, 2 at a time on the 2 cores): 20 to 23 min each (wall_time_s in
# their provenance), 66 min in all, about 2.2 core-hours.
# Run: python -m minirt sweep configs/minigrid_skips_small.yaml --max-parallel 2
name: minigrid_skips_small
algo: ppo
base:
  total_steps: 50000
  checkpoint_every: 10
  eval_episodes: 16
  eval_sampled: true
grid:
  env_id: [MiniGrid-Empty-Random-5x5-v0, MiniGrid-DoorKey-5x5-v0]
  variant:
    CNN w/ proj-from-obs: {skip: proj-from-obs}
    CNN w/ proj-to-action: {skip: proj-to-action}
    CNN w/ all: {skip: all}
  delta: ["1"]
  seed: [0, 1, 2]
