"""What each step of the planner's strategy buys: verified plans on seeded Table II cases as the
steps of ``PlannerSettings.strategy()`` are added one at a time, in the list's order.

    python benches/strategy.py [--cases 500] [--obstacles 1 ... 10] [--seed 0] [--workers 2]

The first row plans with the first attempt alone (the swept search, no point fallback, no
retries, no fallback solvers); each later row adds one step. A step runs only after every earlier one failed, so a
case verified with fewer steps keeps its plan, and each row plans again only the cases the row
before left unverified.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

from fsto import Planner, PlannerSettings, SearchSettings
from fsto.scenarios import table2_case

DEFAULT = PlannerSettings()
# Each step with the settings that include it and every step before it.
STEPS: list[tuple[str, PlannerSettings]] = [
    (
        "first attempt alone",
        replace(
            DEFAULT,
            search=SearchSettings(point_fallback=False),
            ocp=replace(DEFAULT.ocp, fallback=()),
            retry_waits=(),
            retry_moves=(),
            retry_elements=(),
            retry_hold=False,
            retry_straight=False,
        ),
    ),
]
STEPS.append(("+ point fallback", replace(STEPS[-1][1], search=SearchSettings())))
STEPS.append(("+ retry_waits", replace(STEPS[-1][1], retry_waits=DEFAULT.retry_waits)))
STEPS.append(("+ retry_moves", replace(STEPS[-1][1], retry_moves=DEFAULT.retry_moves)))
STEPS.append(("+ retry_elements", replace(STEPS[-1][1], retry_elements=DEFAULT.retry_elements)))
STEPS.append(("+ retry_hold", replace(STEPS[-1][1], retry_hold=DEFAULT.retry_hold)))
STEPS.append(("+ fallback solvers", replace(STEPS[-1][1], ocp=DEFAULT.ocp)))
STEPS.append(("+ retry_straight (the default)", DEFAULT))

_planners: dict[int, Planner] = {}


def _plan(step: int, n_obstacles: int, seed: int) -> tuple[int, int, str, float]:
    planner = _planners.setdefault(step, Planner(STEPS[step][1]))
    began = time.perf_counter()
    status = planner.plan(table2_case(n_obstacles, seed)).status.value
    return n_obstacles, seed, status, time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=500, help="cases per N_obs")
    parser.add_argument("--obstacles", type=int, nargs="+", default=list(range(1, 11)), help="N_obs values")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    args = parser.parse_args()
    todo = [(n, seed) for n in args.obstacles for seed in range(args.seed, args.seed + args.cases)]
    print(f"{len(todo)} cases; each row plans again the cases the row before left unverified")
    print("| step | cases planned | verified (cumulative) | newly verified | outcomes of the rest | median wall ms of the planned |")
    print("|---|---|---|---|---|---|")
    verified = 0
    with ProcessPoolExecutor(args.workers) as pool:
        for step, (label, _) in enumerate(STEPS):
            results = list(pool.map(_plan, [step] * len(todo), *zip(*todo, strict=True), chunksize=8)) if todo else []
            newly = [r for r in results if r[2] == "success"]
            verified += len(newly)
            rest = Counter(r[2] for r in results if r[2] != "success")
            times = sorted(r[3] for r in results)
            median = f"{1e3 * times[len(times) // 2]:.1f}" if times else "-"
            print(f"| {label} | {len(todo)} | {verified} | {len(newly)} | {dict(rest) or '-'} | {median} |")
            todo = [(n, seed) for n, seed, status, _ in results if status != "success"]
    print(f"left unverified: {sorted(todo)}")


if __name__ == "__main__":
    main()
