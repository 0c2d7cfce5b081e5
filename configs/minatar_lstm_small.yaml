# The LSTM rows of the paper's MinAtar table (its table 10: "LSTM" and "CNN w/ skip & aug & lstm") on
# MinAtar/SpaceInvaders-v0 at small scale, with configs/minatar_skips_small.yaml's settings and seeds
# (100,352 agent steps, delta = 1, float32, v0 with sticky actions 0.1, evaluation at the end on 16 episodes
# with the greedy action and the same 16 with sampled actions), so that its CNN row is the comparison for
# "LSTM". The paper's "& aug" on MinAtar is the previous action fed undelayed into the actor's fully
# connected layers (minirt.paper's docstring), minirt's "& exact aug"; its LSTM row's comparison,
# "CNN w/ skip & exact aug", is run here too, as minatar_skips_small does not have it. The actor's
# second-last layer is an LSTM stage (lstm: true).
# Compute, planned: with the LSTM stage's input projection batched over the ticks (commit 979644f), an LSTM
# run is about 1.7 times slower than the CNN's (2 iterations each of CNN w/ skip & exact aug with and without
# lstm, beside 2 other runs on the AMD EPYC's 2 cores: 16 to 19 against 28 agent steps/s; before that commit
# 3.5 times). At the CNN's 130 agent steps/s a core of earlier sessions: about 22 min a run on one core for the
# 6 LSTM runs and 13 min for the 3 others, about 2.9 core-hours, 1.5 hours with 2 at a time. On 2026-12-21
# the same core ran the CNN at 40 agent steps/s alone (36 to 54 over 3 iterations; 24 GFLOP/s on a
# 1024 x 1024 float32 matmul): three times that.
# Provenance: a run whose minirt_commit reads 7d64850e311a-dirty was trained from a checkout of 7d64850 whose
# only changed tracked files were results/minatar_skips_small.csv and its _curves CSV (rewritten by that
# sweep's aggregation in the same checkout): the code was 7d64850's.
# Measured (wall_time_s in each run's provenance.json): the 9 runs took 4.2 run-hours in all, 10 to 57 min
# each as the machine's speed varied from day to day, 2 at a time on the 2 cores.
# Run: python -m minirt sweep configs/minatar_lstm_small.yaml --max-parallel 2
name: minatar_lstm_small
algo: ppo
base:
  total_steps: 100352
  checkpoint_every: 10
  eval_episodes: 16
  eval_sampled: true
grid:
  env_id: [MinAtar/SpaceInvaders-v0]
  variant:
    LSTM: {lstm: true}
    CNN w/ skip & exact aug: {skip: proj-to-action-res, last_actions: 1, last_actions_input: actor}
    CNN w/ skip & exact aug & lstm: {skip: proj-to-action-res, last_actions: 1, last_actions_input: actor, lstm: true}
  delta: ["1"]
  seed: [0, 1, 2]
