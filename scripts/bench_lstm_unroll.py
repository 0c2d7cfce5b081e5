"""The LSTM stage's training unroll: minirt's (one input projection for all ticks) against
``nn.LSTMCell`` called tick by tick, in one process.

    python scripts/bench_lstm_unroll.py [--repeats 5]

The net is the paper's MinAtar actor with the LSTM stage (``PipelinedCNN`` on SpaceInvaders'
10 x 10 x 6 observations, proj-to-action-res), the batch one PPO minibatch of minirt's defaults
(32 ticks x 8 envs), the work one unroll and its backward pass, on one thread. Prints the median
seconds of each (the first repeat of each is a warm-up) and their ratio, and the same net without
the LSTM stage for scale. The tick-by-tick unroll is the baseline: what minirt did before, and
what ``nn.LSTMCell`` invites.
"""
import argparse
import statistics
import time

import torch
from torch import nn

from minirt import PipelinedCNN


class TickByTick(nn.Module):
    """The baseline: an ``nn.LSTMCell`` behind a module of another type, which minirt's LSTM stage
    calls once a tick (as it does the audit's stand-in cell), its input weights read at every tick."""

    def __init__(self, cell: nn.LSTMCell):
        super().__init__()
        self.cell = cell

    def forward(self, x, hc):
        return self.cell(x, hc)


def seconds(net, obs, repeats):
    times = []
    for _ in range(repeats + 1):
        net.zero_grad()
        start = time.perf_counter()
        out, _ = net.unroll(obs, net.initial_state(obs.shape[1]))
        out.square().sum().backward()
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats of each (default: 5)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1; got {args.repeats}")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    obs = torch.rand(32, 8, 10, 10, 6) > 0.9
    net = PipelinedCNN((10, 10, 6), 6, skip="proj-to-action-res", lstm=True)
    (j,) = net.recurrent_layers
    stage = net.layers[j - 1]
    cell = stage.cell
    stage.cell = TickByTick(cell)
    baseline = seconds(net, obs, args.repeats)
    stage.cell = cell
    mine = seconds(net, obs, args.repeats)
    plain = seconds(PipelinedCNN((10, 10, 6), 6, skip="proj-to-action-res"), obs, args.repeats)
    print(f"unroll + backward, 32 ticks x 8 envs, 1 thread, median of {args.repeats}:")
    print(f"  LSTMCell tick by tick {baseline:.3f} s; minirt's {mine:.3f} s: {baseline / mine:.2f} times faster")
    print(f"  the same net without the LSTM stage: {plain:.3f} s")


if __name__ == "__main__":
    main()
