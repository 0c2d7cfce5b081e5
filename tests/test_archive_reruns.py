"""Today's code re-runs archived runs: one run of each family (MiniGrid, MinAtar, MuJoCo), trained again
from its stored config for a short budget, gives the metrics rows its archive holds, row by row. A
change to the training code that alters what a stored result means fails here. MinAtar has two: an
fp32 run and the training report's bf16 run, which is re-run only on a CPU with bf16 instructions (elsewhere
torch emulates bf16, many times slower, and it is skipped with that reason).

Float results agree to the last digit only on the CPU they were computed on (its model and the vector
instructions torch uses: ``minirt.provenance.cpu()``, recorded in every provenance since it existed):
there the rows must match exactly (steps/s aside). An archive from another CPU, or from before the CPU
was recorded, is held to what another CPU can keep: the counts and the episode returns exactly, the
losses within a tolerance: relative 1e-4 in fp32 (a convolution's sums run in another order), and
2e-2 plus 2e-4 absolute in bf16, which a CPU without bf16 instructions emulates with other roundings
(on an AVX2-only CPU the MinAtar run's losses differ from its AMX archive by up to 2e-4). So is an
archive made before a change that rounds otherwise by design (``ROUNDED``)."""

import csv
import json
import math
from pathlib import Path

import pytest
import torch

from minirt import provenance
from minirt.rl import common, ppo, sac

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "results" / "runs"
EXACT = {"recent_return"}  # what the envs and the actions decide: exact on any CPU
CASES = [  # (archived run, algorithm, how far to re-run: PPO iterations or SAC agent steps)
    ("minigrid_small/minigrid-empty-random-5x5-v0-cnn-w-skip-exact-aug-d1_s1", "ppo", 3),
    ("minatar_skips_small/minatar-spaceinvaders-v0-cnn-w-skip-d1_s0", "ppo", 2),  # fp32
    ("minatar_small/minatar-breakout-v0-cnn-w-skip-exact-aug-d1_s0", "ppo", 2),  # bf16
    ("mujoco_aug_small/hopper-v4-three-layers-w-proj-from-obs-exact-aug-d2_s0", "sac", 5600),
    ("minigrid_lstm_small/minigrid-empty-random-5x5-v0-lstm-d1_s0", "ppo", 2),
]
# Runs made before a change that rounds otherwise by design: held to the other-CPU tolerance on any CPU
ROUNDED = {
    "minigrid_lstm_small/minigrid-empty-random-5x5-v0-lstm-d1_s0":
        "made before 979644f, since which the LSTM stage projects all ticks' inputs in one product",
}


def stored_config(run: Path, algo: str):
    config = json.loads((run / "provenance.json").read_text())["config"]
    cls = ppo.PPOConfig if algo == "ppo" else sac.SACConfig
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()})


@pytest.mark.parametrize("name, algo, budget", CASES, ids=[c[0].split("/")[0] for c in CASES])
def test_an_archived_run_trains_again_to_the_same_metrics(name, algo, budget):
    run = RUNS / name
    cfg = stored_config(run, algo)
    if cfg.precision == "bf16" and common.native_bf16() is False:
        # emulated bf16 took 550 s for these 2 iterations on the 2-core CI machine, and is held to a
        # tolerance only; the fp32 MinAtar case above re-runs the same CNN code exactly there
        pytest.skip("this CPU has no bf16 instructions: bf16 is emulated, many times slower")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the sweeps ran
    try:
        rows = (ppo if algo == "ppo" else sac).train(cfg, out=None, progress=False, stop_after=budget)
    finally:
        torch.set_num_threads(threads)
    with (run / "metrics.csv").open() as f:
        stored = list(csv.DictReader(f))[:len(rows)]
    assert len(rows) >= 2 and len(stored) == len(rows)
    same_cpu = json.loads((run / "provenance.json").read_text()).get("cpu") == provenance.cpu() and name not in ROUNDED
    rtol, atol = (1e-4, 1e-7) if cfg.precision == "fp32" else (2e-2, 2e-4)  # used on another CPU only
    for ours, theirs in zip(rows, stored):
        for key, value in theirs.items():
            if key == "steps_per_sec":
                continue
            a, b = float(ours[key]), float(value)
            if same_cpu or key in EXACT or not math.isfinite(b) or b == int(b):
                assert repr(a) == repr(b), (key, ours, theirs)
            else:
                assert abs(a - b) <= atol + rtol * abs(b), (key, a, b, rtol, atol)
