"""Closed-loop replanning on seeded Table II cases: how long a warm re-solve (from the previous plan
shifted by one period) takes, against the cold first plan of the same runs, and how often the
closed loop stays safe.

    python benches/replan_latency.py [--cases 10] [--obstacles 1 5 10] [--period 1.0] [--noise 0.0]

A warm re-solve is a replan that ended verified from the shifted previous plan; the others fell
back to the full pipeline (Stage 1, then the cold solve chain) and are counted apart. Times are
wall ms of the whole ``Planner.plan`` call, and for the warm re-solves also the median of Stage 2
(``stage2.time_s``: the bookkeeping and the solver, not the verifier) and of the solver call
alone (``stage2.solve_time_s``).
"""

from __future__ import annotations

import argparse

import numpy as np

from fsto import PredictionNoise, Replanner, ReplanSettings
from fsto.scenarios import table2_case


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=10)
    parser.add_argument("--obstacles", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--period", type=float, default=1.0)
    parser.add_argument("--noise", type=float, default=0.0, help="prediction noise, m/s (PredictionNoise.speed_sigma)")
    args = parser.parse_args()
    print(
        f"{'N_obs':>5} {'runs':>4} {'safe':>5} {'cycles':>6} {'warm ok':>7} {'warm med':>8} {'warm p90':>8} {'warm p99':>8} "
        f"{'warm iters':>10} {'warm S2 med':>11} {'warm solve med':>14} {'fallback med':>12} {'cold med':>8} "
        f"{'cold iters':>10}  (times in ms)"
    )
    for n in args.obstacles:
        warm: list[float] = []
        fallback: list[float] = []
        warm_iterations, warm_stage2, warm_solve, cold, cold_iterations, safe, cycles = [], [], [], [], [], 0, 0
        replanner = Replanner(replan=ReplanSettings(period=args.period))
        replanner.run(table2_case(n, 10**6))  # builds the solvers outside the measurement
        for seed in range(args.cases):
            noise = PredictionNoise(args.noise, seed)
            replanner.replan = ReplanSettings(period=args.period, noise=noise)
            run = replanner.run(table2_case(n, seed))
            safe += run.safe
            first, *rest = run.cycles
            cycles += len(rest)
            cold.append(first.plan_time_s * 1e3)
            cold_iterations.append(first.iterations)
            for cycle in rest:
                (warm if cycle.warm else fallback).append(cycle.plan_time_s * 1e3)
                if cycle.warm and cycle.plan is not None:
                    warm_iterations.append(cycle.iterations)
                    warm_stage2.append(cycle.plan.stage2.time_s * 1e3)
                    warm_solve.append(cycle.plan.stage2.solve_time_s * 1e3)
        w = np.array(warm)
        print(
            f"{n:>5} {args.cases:>4} {safe:>5} {cycles:>6} {len(w) / max(cycles, 1):>7.1%} {np.median(w):>8.1f} "
            f"{np.percentile(w, 90):>8.1f} {np.percentile(w, 99):>8.1f} {np.median(warm_iterations):>10.0f} "
            f"{np.median(warm_stage2):>11.2f} {np.median(warm_solve):>14.2f} "
            f"{np.median(fallback) if fallback else float('nan'):>12.1f} {np.median(cold):>8.1f} {np.median(cold_iterations):>10.0f}"
        )


if __name__ == "__main__":
    main()
