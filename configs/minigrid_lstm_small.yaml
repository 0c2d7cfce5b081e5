# The LSTM rows of the paper's MiniGrid table (its table 11: "LSTM" and "CNN w/ skip & lstm") at small
# scale, on MiniGrid-Empty-Random-5x5-v0 and DoorKey-5x5: the actor's second-last layer is an LSTM stage
# (lstm: true), with configs/minigrid_small.yaml's settings and seeds, so that its rows PPO, CNN and
# CNN w/ skip are the comparison: 50k agent steps per run, delta = 1, 3 seeds, evaluation at the end on 16 episodes with the
# greedy action and the same 16 with sampled actions, on evaluation seeds no run of another seed shares.
# Compute: 6 runs of about 15 min on one core (estimated from 2 iterations of 25 s each on an AMD EPYC core
# with another job on the other; the LSTM stage loops over ticks): about 1.5 core-hours. Measured: 63 min
# for the 6 runs, 2 at a time, sharing the AMD EPYC's 2 cores with a third process (about 20 min a run).
# MiniGrid-DoorKey-5x5-v0 was added later: 6 more runs, about 2 core-hours planned (20 min a run),
# beside another sweep on the same 2 cores. Measured: 91 min for the 6, 2 at a time, most of it beside
# that sweep's 2 runs (about 30 min a run, wall time).
# Run: python -m minirt sweep configs/minigrid_lstm_small.yaml --max-parallel 2
name: minigrid_lstm_small
algo: ppo
base:
  total_steps: 50000
  checkpoint_every: 10
  eval_episodes: 16
  eval_sampled: true
grid:
  env_id: [MiniGrid-Empty-Random-5x5-v0, MiniGrid-DoorKey-5x5-v0]
  variant:
    LSTM: {lstm: true}
    CNN w/ skip & lstm: {skip: proj-to-action-res, lstm: true}
  delta: ["1"]
  seed: [0, 1, 2]
