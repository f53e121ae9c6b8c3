"""Stage 2 latency and success on seeded Table II cases, IPOPT and fatrop side by side, plus the time
to build a solver in a fresh process.

    python benches/stage2_latency.py [--cases 50] [--obstacles 1 5 10] [--solvers fatrop ipopt]

Stage 2 time is the wall time of the whole stage inside ``Planner.plan`` (warm start, parameters,
solve); success is the planner's verified success among the cases where Stage 1 found a path.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections import Counter

import numpy as np

from fsto import OcpSettings, Planner, PlannerSettings, PlanStatus
from fsto.ocp import ProblemShape, TrajectoryProblem
from fsto.scenarios import table2_case


def build_in_fresh_process(solver: str) -> None:
    began = time.perf_counter()
    problem = TrajectoryProblem(ProblemShape(80, 10, solver, 300, 1e-6))  # type: ignore[arg-type]
    print(f"  {solver}: build {problem.build_time_s * 1e3:.0f} ms ({problem.n_variables} variables, "
          f"{problem.n_rows} constraints; import to built {time.perf_counter() - began:.2f} s after import)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=50)
    parser.add_argument("--obstacles", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--solvers", nargs="+", default=["fatrop", "ipopt"], choices=["fatrop", "ipopt"])
    parser.add_argument("--init", default="search", choices=["search", "straight"])
    parser.add_argument("--build-only", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.build_only:
        build_in_fresh_process(args.build_only)
        return
    print("solver build, N_obs = 10, NE = 80, each in a fresh interpreter:")
    for solver in args.solvers:
        subprocess.run([sys.executable, __file__, "--build-only", solver], check=True)
    print(f"\n{'N_obs':>5} {'solver':>7} {'cases':>5} {'s1 ok':>5} {'s2 ok|s1':>9} {'median ms':>9} {'p99 ms':>8} "
          f"{'max ms':>8} {'iters med':>9}  outcomes")
    for n in args.obstacles:
        for solver in args.solvers:
            planner = Planner(PlannerSettings(ocp=OcpSettings(solver=solver), init=args.init))
            planner.plan(table2_case(n, 10**6))  # builds the solver outside the measurement
            times, iterations, outcomes = [], [], Counter[str]()
            for seed in range(args.cases):
                result = planner.plan(table2_case(n, seed))
                outcomes[result.status.value] += 1
                if result.status is not PlanStatus.SEARCH_FAILED:
                    times.append(result.stage2.time_s * 1e3)
                    iterations.append(result.stage2.iterations)
            ms = np.array(times)
            reached = len(times)
            success = outcomes[PlanStatus.SUCCESS.value] / max(reached, 1)
            print(f"{n:>5} {solver:>7} {args.cases:>5} {reached:>5} {success:>9.1%} {np.median(ms):>9.1f} "
                  f"{np.percentile(ms, 99):>8.1f} {ms.max():>8.1f} {np.median(iterations):>9.0f}  {dict(outcomes)}")


if __name__ == "__main__":
    main()
