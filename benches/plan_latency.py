"""End-to-end ``Planner.plan`` latency and Stage 2 latency and success on seeded Table II cases,
the Riccati solver, fatrop and IPOPT side by side (each alone, without the fallbacks), plus the
time to build a solver in a fresh process.

    python benches/plan_latency.py [--cases 50] [--obstacles 1 5 10] [--solvers riccati fatrop ipopt] [--fallback]

Stage 2 time is the wall time of the whole stage inside ``Planner.plan`` (warm start, parameters,
solve); plan time is the whole call (Stage 1, Stage 2, verifier). Success is the planner's verified
success among the cases where Stage 1 found a path.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections import Counter

import numpy as np

from fsto import OcpSettings, Planner, PlannerSettings, PlanStatus
from fsto.ocp import SOLVERS, ProblemShape, TrajectoryProblem
from fsto.scenarios import table2_case


def build_in_fresh_process(solver: str) -> None:
    began = time.perf_counter()
    problem = TrajectoryProblem(ProblemShape.of(table2_case(10, seed=0), OcpSettings(solver=solver)))  # type: ignore[arg-type]
    if solver == "riccati":
        print(f"  riccati: nothing to build ({problem.build_time_s * 1e3:.2f} ms)")
        return
    print(
        f"  {solver}: build {problem.build_time_s * 1e3:.0f} ms ({problem.n_variables} variables, "
        f"{problem.n_rows} constraints; import to built {time.perf_counter() - began:.2f} s after import)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=50)
    parser.add_argument("--obstacles", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--solvers", nargs="+", default=list(SOLVERS), choices=SOLVERS)
    parser.add_argument("--init", default="search", choices=["search", "straight"])
    parser.add_argument("--fallback", action="store_true", help="keep the default fallbacks (and the Riccati solver's restart)")
    parser.add_argument("--build-only", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.build_only:
        build_in_fresh_process(args.build_only)
        return
    print("solver build, N_obs = 10, NE = 80, each in a fresh interpreter:")
    for solver in args.solvers:
        subprocess.run([sys.executable, __file__, "--build-only", solver], check=True)
    print(
        f"\n{'N_obs':>5} {'solver':>7} {'cases':>5} {'s1 ok':>5} {'s2 ok|s1':>9} {'s2 median':>9} {'s2 p99':>8} "
        f"{'s2 max':>8} {'plan median':>11} {'plan p99':>8} {'iters med':>9}  outcomes (times in ms)"
    )
    for n in args.obstacles:
        for solver in args.solvers:
            ocp = OcpSettings(solver=solver) if args.fallback else OcpSettings(solver=solver, fallback=(), restart_barrier=None)
            planner = Planner(PlannerSettings(ocp=ocp, init=args.init))
            planner.plan(table2_case(n, 10**6))  # builds the solver outside the measurement
            times, totals, iterations, outcomes = [], [], [], Counter[str]()
            for seed in range(args.cases):
                result = planner.plan(table2_case(n, seed))
                outcomes[result.status.value] += 1
                totals.append(result.time_s * 1e3)
                if result.status is not PlanStatus.SEARCH_FAILED:
                    times.append(result.stage2.time_s * 1e3)
                    iterations.append(result.stage2.iterations)
            ms, plan_ms = np.array(times), np.array(totals)
            reached = len(times)
            success = outcomes[PlanStatus.SUCCESS.value] / max(reached, 1)
            print(
                f"{n:>5} {solver:>7} {args.cases:>5} {reached:>5} {success:>9.1%} {np.median(ms):>9.1f} "
                f"{np.percentile(ms, 99):>8.1f} {ms.max():>8.1f} {np.median(plan_ms):>11.1f} {np.percentile(plan_ms, 99):>8.1f} "
                f"{np.median(iterations):>9.0f}  {dict(outcomes)}"
            )


if __name__ == "__main__":
    main()
