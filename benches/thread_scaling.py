"""Whole plans on several threads sharing one Planner, against the same plans one after another.

    python benches/thread_scaling.py [--cases 16] [--obstacles 1 5 10] [--threads 2] [--rounds 5]

Each round plans Table II cases 0..cases-1 at every N_obs once in a row and once through a pool of
``--threads`` threads, and prints the ratio of the two wall times; the median ratio ends the run.
A ratio of 1 / threads would mean nothing is serialized; what holds the GIL (the verifier, the
bookkeeping around the solver) pushes it up.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

from fsto import Planner
from fsto.scenarios import table2_case


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=16)
    parser.add_argument("--obstacles", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    cases = [table2_case(n, seed) for n in args.obstacles for seed in range(args.cases)]
    planner = Planner()
    # A first pass outside the measurement: a plan that falls back to a CasADi solver builds it there.
    with ThreadPoolExecutor(args.threads) as pool:
        list(pool.map(planner.plan, cases))
    ratios = []
    for _ in range(args.rounds):
        started = time.perf_counter()
        for scenario in cases:
            planner.plan(scenario)
        alone = time.perf_counter() - started
        with ThreadPoolExecutor(args.threads) as pool:
            started = time.perf_counter()
            list(pool.map(planner.plan, cases))
            shared = time.perf_counter() - started
        ratios.append(shared / alone)
        print(
            f"{len(cases)} plans: one after another {alone * 1e3:.0f} ms, on {args.threads} threads {shared * 1e3:.0f} ms, "
            f"ratio {shared / alone:.2f}"
        )
    print(f"median ratio {statistics.median(ratios):.2f} over {args.rounds} rounds")


if __name__ == "__main__":
    main()
