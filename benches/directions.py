"""Stage 1's move sets on start-to-goal directions of every kind: the any-direction family
(:func:`fsto.scenarios.any_direction_case`), planned with each move set as the first search.

    python benches/directions.py [--cases 200] [--obstacles 1 5 10] [--moves forward toward_goal omni] [--workers 2]

Per move set and N_obs: how often the first search found a path, and Stage 1 at all (after the
plan's retries, as Table II counts it), verified plans, how far the rough path closes the
distance from the start to the goal (the body's centre G; the median fraction, 1 = it ends at the
goal), the plan's median and p99 wall time, and the median iterations of Stage 2.
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from fsto import Planner, PlannerSettings, SearchSettings
from fsto.rough import searched_point
from fsto.scenarios import any_direction_case


def run(moves: str, n: int, seed: int) -> tuple[str, int, bool, bool, bool, float, float, int]:
    settings = PlannerSettings(search=replace(SearchSettings(), moves=moves))  # type: ignore[arg-type]
    scenario = any_direction_case(n, seed)
    planner = _planner(settings)
    started = time.perf_counter()
    result = planner.plan(scenario)
    wall = time.perf_counter() - started
    start = searched_point(scenario, settings.search, scenario.start)
    goal = searched_point(scenario, settings.search, scenario.goal)
    closed = math.nan
    path = result.stage1.path
    if path is not None and len(path.x):
        before = math.hypot(goal[0] - start[0], goal[1] - start[1])
        closed = (before - math.hypot(goal[0] - path.x[-1], goal[1] - path.y[-1])) / before
    first = result.stage1.status.value == "found" and result.stage1.retries == 0
    found = result.stage1.status.value == "found"
    return moves, n, first, found, result.verified, closed, wall, result.stage2.iterations


_PLANNERS: dict[PlannerSettings, Planner] = {}


def _planner(settings: PlannerSettings) -> Planner:
    if settings not in _PLANNERS:
        _PLANNERS[settings] = Planner(settings)
    return _PLANNERS[settings]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--obstacles", type=int, nargs="+", default=[1, 5, 10])
    parser.add_argument("--moves", nargs="+", default=["forward", "toward_goal", "omni"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(m, n, args.seed + i) for n in args.obstacles for i in range(args.cases) for m in args.moves]
    with ProcessPoolExecutor(args.workers) as pool:
        # Builds each worker's solvers before the cases are timed.
        list(
            pool.map(
                run,
                [m for m in args.moves for _ in range(args.workers)],
                [1] * len(args.moves) * args.workers,
                [10**9] * len(args.moves) * args.workers,
            )
        )
        rows = list(pool.map(run, *zip(*jobs), chunksize=4))
    print(f"any-direction family, {args.cases} cases per N_obs, seeds {args.seed}..{args.seed + args.cases - 1}\n")
    print(
        "| moves | N_obs | first search found | Stage 1 found | verified | distance closed "
        "| plan median ms | plan p99 ms | iterations median |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n in args.obstacles:
        for m in args.moves:
            mine = [r for r in rows if r[0] == m and r[1] == n]
            first = 100 * np.mean([r[2] for r in mine])
            found = 100 * np.mean([r[3] for r in mine])
            verified = 100 * np.mean([r[4] for r in mine])
            closed = np.nanmedian([r[5] for r in mine])
            walls = np.array([r[6] for r in mine]) * 1e3
            iterations = np.median([r[7] for r in mine])
            print(
                f"| {m} | {n} | {first:.1f} % | {found:.1f} % | {verified:.1f} % | {closed:.2f} | {np.median(walls):.1f} | "
                f"{np.percentile(walls, 99):.1f} | {iterations:.0f} |"
            )


if __name__ == "__main__":
    main()
