"""Fleets in the warehouse: prioritized planning against each vehicle planned alone.

For each fleet size and seed (``fsto.scenarios.warehouse_fleet``): every vehicle planned alone,
ignoring the others (the baseline: how many vehicles alone verify, how many of those plans run
into another vehicle), then the fleet (``fsto.fleet.plan_fleet``: status, rounds, wall time).
"Fleet success where alone" counts the fleets that succeed among those whose every vehicle alone
verifies. Fleets run in parallel worker processes, each fleet on one.

With ``--closed-loop``, each fleet instead runs in closed loop (``fsto.replan.FleetReplanner``):
every ``--period`` seconds over ``--duration`` each vehicle replans in priority order, warm from
its previous plan, against the external obstacles' predictions (off by ``--noise`` m/s, seeded by
the fleet's seed), and every vehicle's executed motion is certified against the external
obstacles' true motion and the other vehicles' executed motion. The table gives the fleets whose
every run is certified clear, what the vehicles executed after their replans (their new plan, the
rest of the previous one, or braking), the share of replans that verified warm, and the wall time
of a cycle (every vehicle's replan).

    python benches/fleet.py [--vehicles 2 5 10 20] [--cases 20] [--obstacles 10] [--workers 2]
    python benches/fleet.py --closed-loop [--vehicles 2 5 10] [--cases 10] [--period 1.5] [--duration 30] [--noise 0]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from fsto import Planner, PredictionNoise, ReplanSettings
from fsto.fleet import FleetStatus, independent, plan_fleet, verify_fleet
from fsto.replan import FleetReplanner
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


def closed_loop(
    vehicles: int, obstacles: int, seed: int, period: float, duration: float, noise: float
) -> tuple[int, bool, list[str], int, list[float]]:
    """One fleet in closed loop: (vehicles, every run certified clear, what each vehicle executed
    in each cycle, replans that verified warm, each cycle's wall seconds over every vehicle)."""
    replan = ReplanSettings(period=period, duration=duration, noise=PredictionNoise(noise, seed))
    run = FleetReplanner(replan=replan).run(warehouse_fleet(vehicles, obstacles, seed))
    executed = [cycle.executed for simulation in run.runs for cycle in simulation.cycles]
    warm = sum(cycle.warm for simulation in run.runs for cycle in simulation.cycles)
    cycles = np.sum([[cycle.plan_time_s for cycle in simulation.cycles] for simulation in run.runs], axis=0)
    return vehicles, run.safe, executed, warm, [float(seconds) for seconds in cycles]


def report_closed_loop(args: argparse.Namespace) -> None:
    jobs = [(n, args.obstacles, args.seed + i, args.period, args.duration, args.noise) for n in args.vehicles for i in range(args.cases)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(closed_loop, *zip(*jobs)))
    print(
        f"warehouse fleets in closed loop, {args.obstacles} external movers, a replan every {args.period:g} s over "
        f"{args.duration:g} s, prediction noise {args.noise:g} m/s, {args.cases} seeds from {args.seed} per size\n"
    )
    print(
        "| vehicles | fleets | certified clear | executed: new plan | previous plan | brake | verified warm | "
        "cycle median ms | cycle p90 ms | cycle max ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in args.vehicles:
        mine = [row for row in rows if row[0] == n]
        executed = [kind for row in mine for kind in row[2]]
        cycles = np.array([seconds for row in mine for seconds in row[4]]) * 1e3
        share = {kind: 100 * executed.count(kind) / len(executed) for kind in ("plan", "previous", "brake")}
        print(
            f"| {n} | {len(mine)} | {sum(row[1] for row in mine)} | {share['plan']:.1f} % | {share['previous']:.1f} % | "
            f"{share['brake']:.1f} % | {100 * sum(row[3] for row in mine) / len(executed):.1f} % | {np.median(cycles):.0f} | "
            f"{np.percentile(cycles, 90):.0f} | {cycles.max():.0f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=[2, 5, 10, 20])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--obstacles", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--closed-loop", action="store_true", help="run each fleet in closed loop instead")
    parser.add_argument("--period", type=float, default=1.5, help="closed loop: seconds between replans")
    parser.add_argument("--duration", type=float, default=30.0, help="closed loop: seconds simulated")
    parser.add_argument("--noise", type=float, default=0.0, help="closed loop: prediction noise, m/s (PredictionNoise.speed_sigma)")
    args = parser.parse_args()
    if args.closed_loop:
        report_closed_loop(args)
        return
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
