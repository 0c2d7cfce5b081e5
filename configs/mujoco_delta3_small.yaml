# MuJoCo Hopper at delta = 3 (each layer takes 3 env steps), where the paper's figure 3 shows the skip
# connections' largest advantage; the same small scale as configs/mujoco_small.yaml: 15k agent steps per
# run (45k env steps), learning from step 5000, evaluation every 5k steps on 8 episodes with the mean
# action and the same 8 with sampled actions, on evaluation seeds no run of another
# seed shares (the runs of one seed play the same episodes in every variant). "& aug" appends
# the last 2 actions to the observation (as the paper's SAC code does).
# Compute: 12 runs of about 4 to 6 min on one core: about 1 core-hour. Seeds 3 and 4 were added later
# (5 seeds where the cost allows): 8 more runs, about 40 core-minutes, 20 min with 2 at a time.
# Measured: 25 min for the 8, 2 at a time, beside another sweep of 2 runs on the same AMD EPYC's 2 cores.
# Run: python -m minirt sweep configs/mujoco_delta3_small.yaml --max-parallel 2
name: mujoco_delta3_small
algo: sac
base:
  total_steps: 15000
  learning_starts: 5000
  checkpoint_every: 5000
  eval_every: 5000
  eval_episodes: 8
  eval_sampled: true
grid:
  env_id: [Hopper-v4]
  variant:
    SAC: {agent: instantaneous}
    three layers: {}
    three layers w/ proj-from-obs: {skip: proj-from-obs}
    three layers w/ proj-from-obs & aug: {skip: proj-from-obs, last_actions: 2}
  delta: ["3"]
  seed: [0, 1, 2, 3, 4]
