"""End-to-end Stage 1 latency from Python: rasterization + search on Table II cases, the
pure-Python reference on the same cases, and the 401 x 101 x 401 grid with its peak memory.

    python benches/stage1_latency.py [--cases 300] [--obstacles 10] [--reference-cases 30]
"""

from __future__ import annotations

import argparse
import hashlib
import math
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

import fsto
import reference
from fsto.rough import SearchSettings, obstacle_samples, rough_plan
from fsto.scenarios import table2_case


def stage1(scenario: fsto.model.Scenario, settings: SearchSettings) -> fsto.SearchResult | None:
    """Stage 1 as the planner runs it: grid, sampling, start checks, rasterization and search."""
    try:
        return rough_plan(scenario, settings).result
    except fsto.StartBlockedError:
        return None


def large_scenario(seed: int) -> fsto.model.Scenario:
    """A Table II case scaled tenfold: 400 m x 100 m over 400 s, about 16 million grid nodes."""
    scenario = table2_case(10, seed=seed)
    scale = np.array([10.0, 10.0])
    obstacles = tuple(
        fsto.model.Obstacle(o.radius, fsto.model.Bezier(o.trajectory.points * scale, 400.0))  # type: ignore[union-attr]
        for o in scenario.obstacles
    )
    return fsto.model.Scenario(fsto.model.MapBounds(0, 400, 0, 100), 400.0, fsto.model.State(0, 50), fsto.model.State(400, 50), obstacles)


def large_grid() -> None:
    """Runs in a child process so that its peak RSS is its own."""
    big = large_scenario(1)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    began = time.perf_counter()
    plan = rough_plan(big)
    occupancy, result = plan.occupancy, plan.result
    elapsed = time.perf_counter() - began
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(
        f"large grid {occupancy.grid.nx} x {occupancy.grid.ny} x {occupancy.grid.nt}: {elapsed * 1e3:.1f} ms "
        f"({result.status}, {result.expanded} expanded), peak RSS {peak / 1024:.1f} MB "
        f"(+{(peak - before) / 1024:.1f} MB over the interpreter with numpy and fsto loaded)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=300)
    parser.add_argument("--obstacles", type=int, default=10)
    parser.add_argument("--reference-cases", type=int, default=30)
    parser.add_argument("--large-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.large_only:
        large_grid()
        return
    settings = SearchSettings()
    scenarios = [table2_case(args.obstacles, seed) for seed in range(args.cases)]
    for scenario in scenarios[:20]:
        stage1(scenario, settings)
    grid = fsto.Grid(0, 40, 0, 10, 40, 1, 1, 1)
    forward = fsto.MoveSet.forward()
    samples = [obstacle_samples(scenario, grid, settings.samples_per_step) for scenario in scenarios]

    def core(
        scenario: fsto.model.Scenario, sample: tuple[np.ndarray, np.ndarray, list[float]], reachable_from: tuple[float, float] | None
    ) -> tuple[float, fsto.SearchResult | None]:
        t, positions, radii = sample
        began = time.perf_counter()
        occupancy = fsto.rasterize(
            grid,
            t,
            positions[..., 0],
            positions[..., 1],
            radii,
            ego_radius=2.0,
            ego_offset=scenario.vehicle.centre_offset,
            moves=forward,
            reachable_from=reachable_from,
        )
        try:
            result = fsto.search(occupancy, forward, (0.0, 5.0), (40.0, 5.0))
        except fsto.StartBlockedError:
            result = None
        return time.perf_counter() - began, result

    # Rasterization of the nodes reachable from the start, as the planner calls it, and of the
    # whole grid; each right after the planner's Stage 1 of the case (caches as in a planning
    # loop) and once more back to back (caches warm).
    full_times, results = [], []
    for label, reachable_from in (("reachable from the start", (0.0, 5.0)), ("whole grid", None)):
        after_stage1, back_to_back = [], []
        for scenario, sample in zip(scenarios, samples):
            began = time.perf_counter()
            stage1(scenario, settings)
            full_times.append(time.perf_counter() - began)
            elapsed, result = core(scenario, sample, reachable_from)
            after_stage1.append(elapsed)
            back_to_back.append(core(scenario, sample, reachable_from)[0])
            results.append(result)
        for when, values in (("after Stage 1", after_stage1), ("back to back", back_to_back)):
            ms = np.array(values) * 1e3
            print(
                f"rasterize ({label}) + search calls {when}, paper grid, {args.obstacles} obstacles, {args.cases} cases: "
                f"median {np.median(ms):.4f} ms, p99 {np.percentile(ms, 99):.4f} ms, max {ms.max():.4f} ms"
            )
    ms = np.array(full_times) * 1e3
    print(
        f"scenario to path (with sampling), paper grid, {args.obstacles} obstacles, {len(ms)} runs: median {np.median(ms):.4f} ms, "
        f"p99 {np.percentile(ms, 99):.4f} ms, max {ms.max():.4f} ms"
    )
    found = sum(result is not None and result.found for result in results[: args.cases])
    blocked = sum(result is None for result in results[: args.cases])
    print(f"found {found}, start blocked {blocked} of {args.cases}")

    ref_times, fast_times, warm_times = [], [], []
    ref_grid = reference.RefGrid.of(0, 40, 0, 10, 40, 1, 1, 1)
    moves = fsto.MoveSet.forward().steps
    for scenario, sample in list(zip(scenarios, samples))[: args.reference_cases]:
        t, positions, radii = sample
        began = time.perf_counter()
        occupied = reference.rasterize(
            ref_grid,
            t.tolist(),
            positions[..., 0].tolist(),
            positions[..., 1].tolist(),
            radii,
            scenario.vehicle.radius,
            scenario.vehicle.centre_offset,
            math.sqrt(2.0),
            "swept",
        )
        if not occupied[0, 5, 0]:
            reference.search(ref_grid, occupied, moves, (0.0, 5.0), (40.0, 5.0), fsto.DEFAULT_GOAL_WEIGHT)
        ref_times.append(time.perf_counter() - began)
        # Right after a reference run fsto starts with cold caches; then again back to back.
        fast_times.append(core(scenario, sample, (0.0, 5.0))[0])
        warm_times.append(core(scenario, sample, (0.0, 5.0))[0])
    warm = np.median(warm_times)
    print(
        f"pure-Python reference on {args.reference_cases} of the cases: median {np.median(ref_times) * 1e3:.1f} ms; "
        f"fsto on the same cases {warm * 1e3:.4f} ms back to back ({np.median(ref_times) / warm:.0f}x faster), "
        f"{np.median(fast_times) * 1e3:.4f} ms right after each reference run ({np.median(ref_times) / np.median(fast_times):.0f}x)"
    )
    subprocess.run([sys.executable, __file__, "--large-only"], check=True)
    released_gil()


def two_thread_ratio(jobs: list[Callable[[], None]], repeats: int = 7) -> tuple[float, float, float]:
    """Median over ``repeats`` of the jobs run one after the other and on one thread each, and
    the median of the ratios."""
    for job in jobs:
        job()
    sequential, parallel, ratios = [], [], []
    for _ in range(repeats):
        began = time.perf_counter()
        for job in jobs:
            job()
        sequential.append(time.perf_counter() - began)
        threads = [threading.Thread(target=job) for job in jobs]
        began = time.perf_counter()
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        parallel.append(time.perf_counter() - began)
        ratios.append(parallel[-1] / sequential[-1])
    return float(np.median(sequential)), float(np.median(parallel)), float(np.median(ratios))


def released_gil() -> None:
    """Rasterization and search of two large grids one after the other and on two threads at once:
    with the GIL released around the Rust work, the threads take about half the time. The same
    measurement of SHA-256 over 64 MiB (hashlib releases the GIL too) shows what the machine's two
    cores give a job that shares nothing."""

    def stage1_job(seed: int) -> Callable[[], None]:
        big = large_scenario(seed)
        grid = fsto.Grid(0, 400, 0, 100, 400, 1, 1, 1)
        t, positions, radii = obstacle_samples(big, grid, 2)
        x, y = np.ascontiguousarray(positions[..., 0]), np.ascontiguousarray(positions[..., 1])

        def run() -> None:
            for _ in range(20):
                occupancy = fsto.rasterize(grid, t, x, y, radii, ego_radius=2.0, moves=fsto.MoveSet.forward())
                fsto.search(occupancy, fsto.MoveSet.forward(), (0.0, 50.0), (400.0, 50.0))

        return run

    data = bytes(64 << 20)
    for label, jobs in (
        ("large-grid rasterize + search, 20 calls a thread", [stage1_job(1), stage1_job(2)]),
        ("sha256 of 64 MiB, twice a thread", [lambda: [hashlib.sha256(data).digest() for _ in range(2)]] * 2),
    ):
        sequential, parallel, ratio = two_thread_ratio(jobs)
        print(
            f"two threads, {label}: sequential {sequential * 1e3:.1f} ms, two threads {parallel * 1e3:.1f} ms "
            f"(median ratio of 7 runs {ratio:.2f})"
        )


if __name__ == "__main__":
    main()
