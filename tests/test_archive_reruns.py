"""Today's code re-runs archived runs: one run of each family (MiniGrid, MinAtar, MuJoCo), trained again
from its stored config for a short budget, gives the metrics rows its archive holds, row by row, to
the last digit (steps/s aside). A change to the training code that alters what a stored result means
fails here."""

import csv
import json
from pathlib import Path

import pytest
import torch

from minirt.rl import ppo, sac

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "results" / "runs"
CASES = [  # (archived run, algorithm, how far to re-run: PPO iterations or SAC agent steps)
    ("minigrid_small/minigrid-empty-random-5x5-v0-cnn-w-skip-exact-aug-d1_s1", "ppo", 3),
    ("minatar_small/minatar-breakout-v0-cnn-w-skip-exact-aug-d1_s0", "ppo", 2),
    ("mujoco_aug_small/hopper-v4-three-layers-w-proj-from-obs-exact-aug-d2_s0", "sac", 5600),
]


def stored_config(run: Path, algo: str):
    config = json.loads((run / "provenance.json").read_text())["config"]
    cls = ppo.PPOConfig if algo == "ppo" else sac.SACConfig
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()})


@pytest.mark.parametrize("name, algo, budget", CASES, ids=[c[0].split("/")[0] for c in CASES])
def test_an_archived_run_trains_again_to_the_same_metrics(name, algo, budget):
    run = RUNS / name
    cfg = stored_config(run, algo)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the sweeps ran
    try:
        rows = (ppo if algo == "ppo" else sac).train(cfg, out=None, progress=False, stop_after=budget)
    finally:
        torch.set_num_threads(threads)
    with (run / "metrics.csv").open() as f:
        stored = list(csv.DictReader(f))[:len(rows)]
    assert len(rows) >= 2 and len(stored) == len(rows)
    for ours, theirs in zip(rows, stored):
        for key, value in theirs.items():
            if key != "steps_per_sec":
                assert repr(float(ours[key])) == repr(float(value)) or ours[key] == value == "nan", (key, ours, theirs)
