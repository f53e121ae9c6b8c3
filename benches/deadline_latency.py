"""Plan time against the time budget: p50 / p99 / max of ``Planner.plan(..., budget_s=...)`` over
seeded Table II cases, and what the plans said, for budgets of 20, 50 and 200 ms.

    python benches/deadline_latency.py [--cases 30] [--budgets 20 50 200] [--obstacles 1 ... 10] [--seed 0] [--motion-scale 1]

The planner is prepared first (every solver a budget may pick is built), as a service would at
start-up; a plan is within its budget when its wall time, measured around the call, is at most
budget + 5 ms. Hard cases: ``--seed 5000 --obstacles 10 --motion-scale 1.5`` (held-out seeds, the
obstacles still moving at t_f, where more solves fall back).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from fsto import Planner, PlanStatus
from fsto.scenarios import table2_case


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=30, help="cases per N_obs, N_obs = 1..10")
    parser.add_argument("--budgets", type=float, nargs="+", default=[20.0, 50.0, 200.0], help="budgets in ms")
    parser.add_argument("--obstacles", type=int, nargs="+", default=list(range(1, 11)), help="N_obs values")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--motion-scale", type=float, default=1.0, help="obstacles take this many horizons to travel their curves")
    args = parser.parse_args()
    planner = Planner()
    began = time.perf_counter()
    built = planner.prepare(args.obstacles)
    print(f"prepared {built} solvers in {time.perf_counter() - began:.1f} s")
    seeds = range(args.seed, args.seed + args.cases)
    scenarios = [table2_case(n, seed, motion_scale=args.motion_scale) for n in args.obstacles for seed in seeds]
    for budget in args.budgets:
        times, outcomes, safe = [], Counter[str](), 0
        for scenario in scenarios:
            called = time.perf_counter()
            result = planner.plan(scenario, budget_s=budget / 1e3)
            times.append((time.perf_counter() - called) * 1e3)
            outcomes[result.status.value] += 1
            safe += result.status is PlanStatus.DEADLINE and result.verification is not None and result.verification.passed
        ms = np.array(times)
        late = int((ms > budget + 5.0).sum())
        print(
            f"budget {budget:.0f} ms, {len(ms)} plans: p50 {np.median(ms):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms, "
            f"max {ms.max():.1f} ms, over budget + 5 ms: {late}; {dict(outcomes)}; deadline results with a verified trajectory: {safe}"
        )


if __name__ == "__main__":
    main()
