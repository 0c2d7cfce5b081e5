# MinAtar at small scale (500k agent steps per run; the paper trains 10M), v0 as the paper,
# sticky actions 0.1 (MinAtar's default). Run: python -m minirt sweep configs/minatar_small.yaml
# bf16 autocast (precision: bf16) for speed: about 1.7x on a CPU with AMX, about 40 min per run on one
# core of the 2-core CI machine. A CPU without bf16 instructions (AVX2 only) emulates bf16, many times
# slower than fp32: a run warns there, and at these settings takes many hours.
# The runs do not fit one machine session: run a part at a time
# (--only env_id=MinAtar/Breakout-v0); finished runs are archived in results/runs/minatar_small/.
# Evaluation every 100k steps: 16 episodes with the greedy action, in the delayed setting.
# "& aug" appends the last action to the observation; "& exact aug" feeds the agent's own last action
# into the actor's fully connected layers undelayed (last_actions_input: actor), as the paper's PPO code
# does with add_last_action. Only Breakout has run it: --only variant="CNN w/ skip & exact aug".
name: minatar_small
algo: ppo
base:
  total_steps: 500000
  checkpoint_every: 20
  eval_every: 100000
  eval_episodes: 16
  precision: bf16
grid:
  env_id: [MinAtar/Breakout-v0, MinAtar/Freeway-v0, MinAtar/SpaceInvaders-v0]
  variant:
    PPO: {agent: instantaneous}
    CNN: {}
    CNN w/ skip: {skip: proj-to-action-res}
    CNN w/ skip & aug: {skip: proj-to-action-res, last_actions: 1}
    Sequential CNN w/ aug: {agent: sequential, last_actions: 1}
    CNN w/ skip & exact aug: {skip: proj-to-action-res, last_actions: 1, last_actions_input: actor}
  delta: ["1"]
  seed: [0, 1, 2]
