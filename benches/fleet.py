"""Fleets in the warehouse: prioritized planning against each vehicle planned alone.

For each fleet size and seed (``fsto.scenarios.warehouse_fleet``): every vehicle planned alone,
ignoring the others (the baseline: how many vehicles alone verify, how many of those plans run
into another vehicle), then the fleet (``fsto.fleet.plan_fleet``: status, rounds, wall time).
"Fleet success where alone" counts the fleets that succeed among those whose every vehicle alone
verifies. Fleets run in parallel worker processes, each fleet on one.

    python benches/fleet.py [--vehicles 2 5 10 20] [--cases 20] [--obstacles 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from fsto import Planner
from fsto.fleet import FleetStatus, independent, plan_fleet, verify_fleet
from fsto.scenarios import warehouse_fleet

_PLANNER: Planner | None = None


def run(vehicles: int, obstacles: int, seed: int) -> tuple[int, bool, int, int, str, int, float]:
    """One fleet: (vehicles, all verify alone, alone verified, alone running into another, fleet
    status, rounds, fleet wall seconds)."""
    global _PLANNER
    _PLANNER = _PLANNER or Planner()
    fleet = warehouse_fleet(vehicles, obstacles, seed)
    alone = independent(fleet, _PLANNER)
    reports = verify_fleet(fleet, alone)
    collided = sum(1 for report in reports if report is not None and "collision" in report.failures)
    verified = sum(result.verified for result in alone)
    began = time.perf_counter()
    result = plan_fleet(fleet, _PLANNER)
    wall = time.perf_counter() - began
    return vehicles, verified == vehicles, verified, collided, result.status.value, result.rounds, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=[2, 5, 10, 20])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--obstacles", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(n, args.obstacles, args.seed + i) for n in args.vehicles for i in range(args.cases)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, *zip(*jobs)))
    print(f"warehouse fleets, {args.obstacles} external movers, {args.cases} seeds from {args.seed} per size\n")
    print(
        "| vehicles | fleets | every vehicle verifies alone | fleet success where alone | fleet success | "
        "alone: plans into another vehicle | rounds median | fleet wall median ms | fleet wall p90 ms | max ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in args.vehicles:
        mine = [row for row in rows if row[0] == n]
        alone_ok = [row for row in mine if row[1]]
        success = [row for row in mine if row[4] == FleetStatus.SUCCESS.value]
        where = sum(row[4] == FleetStatus.SUCCESS.value for row in alone_ok)
        collided = sum(row[3] for row in mine) / max(1, sum(row[2] for row in mine))
        walls = np.array([row[6] for row in mine]) * 1e3
        print(
            f"| {n} | {len(mine)} | {len(alone_ok)} | {where} of {len(alone_ok)} ({100 * where / max(1, len(alone_ok)):.0f} %) | "
            f"{len(success)} | {100 * collided:.0f} % of the verified | {np.median([row[5] for row in mine]):.0f} | "
            f"{np.median(walls):.0f} | {np.percentile(walls, 90):.0f} | {walls.max():.0f} |"
        )


if __name__ == "__main__":
    main()
