"""Time to solve the augmented (delayed) MDP exactly, up to about a million states.

    python scripts/bench_regret.py

For each size it builds ``minirt.regret.DelayedMDP`` and runs ``solve_average`` (relative
value iteration to a certified gain gap below 1e-11), and for sticky guessing checks the
result against the closed form. Prints one line per size; times are wall-clock seconds on
this machine, median of ``--repeats`` runs.
"""
import argparse
import os
import platform
import statistics
import time

import numpy as np

from minirt import regret as rg


def random_mdp(S, A, seed):
    rng = np.random.default_rng(seed)
    return rg.TabularMDP(rng.dirichlet(np.ones(S), size=(S, A)), rng.random((S, A)), name=f"random(S={S}, A={A})")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    print(f"{'model':<32} {'d':>2} {'states':>10} {'iters':>6} {'build s':>8} {'solve s':>8}  check")
    cases = [(rg.sticky_guessing(4, 0.5), d) for d in (5, 9)]
    cases += [(rg.action_chain(4, 0.8), d) for d in (8, 12, 14, 16)]
    cases += [(random_mdp(4, 4, seed=0), d) for d in (5, 7, 8, 9)]
    for mdp, d in cases:
        builds, solves = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            delayed = rg.DelayedMDP(mdp, d)
            t1 = time.perf_counter()
            sol = rg.solve_average(delayed)
            t2 = time.perf_counter()
            builds.append(t1 - t0)
            solves.append(t2 - t1)
        check = ""
        if mdp.name.startswith("sticky"):
            exact = 1 - rg.sticky_delay_regret(4, 0.5, d)
            check = f"|gain - closed form| = {abs(sol.gain - exact):.1e}"
        print(f"{mdp.name:<32} {d:>2} {delayed.num_states:>10,} {sol.iterations:>6} "
              f"{statistics.median(builds):>8.2f} {statistics.median(solves):>8.2f}  {check}")


if __name__ == "__main__":
    main()
