"""What a 400 x 400 map image costs Stage 1: reading the ROS map, merging its cells into boxes,
rasterizing them for the grid (once), and a plan's Stage 1 before and after the layer is kept.

The map is a 40 m x 40 m hall at 0.1 m: walls, rows of shelves and clutter, seeded. Times are
medians over ``--repeats`` fresh maps (each step from scratch), Stage 1 over the same scene.

    python benches/static_map.py [--repeats 20] [--size 400]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import fsto
from fsto import MapBounds, OccupancyMap, State, StaticGeometry
from fsto.map_file import save_map
from fsto.rough import SearchSettings, grid_of, rough_plan, scenario_moves
from fsto.scenarios import WAREHOUSE_VEHICLE

RESOLUTION = 0.1


def hall(size: int, seed: int) -> np.ndarray:
    """Occupied cells of a size x size hall: walls a cell thick, shelf rows 1 m deep every 5 m with
    gaps, and clutter of small boxes."""
    rng = np.random.default_rng(seed)
    cells = np.zeros((size, size), dtype=bool)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = True
    for row in range(45, size - 40, 50):
        for start in range(40, size - 60, 90):
            cells[row : row + 10, start : start + 70] = True
    for _ in range(size // 2):
        r, c = rng.integers(5, size - 8, size=2)
        cells[r : r + rng.integers(1, 4), c : c + rng.integers(1, 4)] = True
    # No clutter within 6 m of the start and goal corners (a 1.6 m vehicle 2.5 m from two walls).
    clear = round(6.0 / RESOLUTION)
    cells[size - clear : size - 1, 1:clear] = False
    cells[1:clear, size - clear : size - 1] = False
    return cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--size", type=int, default=400, help="map image side in pixels (default 400)")
    args = parser.parse_args()
    steps: dict[str, list[float]] = {"read map (YAML + image)": [], "merge cells into boxes": [], "rasterize for the grid": []}
    stage1_first, stage1_later = [], []
    settings = SearchSettings(moves="omni")
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(args.repeats):
            path = Path(folder) / f"hall{seed}.yaml"
            save_map(OccupancyMap(hall(args.size, seed), RESOLUTION), path)
            began = time.perf_counter()
            grid_map = OccupancyMap.load(path)
            steps["read map (YAML + image)"].append(time.perf_counter() - began)
            began = time.perf_counter()
            geometry = StaticGeometry((), (grid_map,))
            geometry.flat_vertices()
            steps["merge cells into boxes"].append(time.perf_counter() - began)
            side = args.size * RESOLUTION
            scenario = fsto.Scenario(
                MapBounds(0.0, side, 0.0, side), 60.0, State(2.5, 2.5), State(side - 2.5, side - 2.5), (), WAREHOUSE_VEHICLE, geometry
            )
            grid = grid_of(scenario, settings)
            vertices, counts = geometry.flat_vertices()
            began = time.perf_counter()
            fsto._core.rasterize_static(
                grid, vertices, counts, ego_radius=scenario.vehicle.radius, moves=scenario_moves(scenario, settings), mode="swept"
            )
            steps["rasterize for the grid"].append(time.perf_counter() - began)
            began = time.perf_counter()
            rough_plan(scenario, settings)
            stage1_first.append(time.perf_counter() - began)
            began = time.perf_counter()
            rough_plan(replace(scenario, start=State(2.5, 3.5)), settings)
            stage1_later.append(time.perf_counter() - began)
        pieces = len(geometry)
    print(f"{args.size} x {args.size} map at {RESOLUTION} m ({pieces} boxes in the last), {args.repeats} maps, medians:")
    print("| step | median ms | max ms |\n|---|---|---|")
    for name, times in steps.items():
        print(f"| {name} | {np.median(times) * 1e3:.2f} | {np.max(times) * 1e3:.2f} |")
    print(f"| Stage 1 of the first plan (layer rasterized) | {np.median(stage1_first) * 1e3:.2f} | {np.max(stage1_first) * 1e3:.2f} |")
    print(f"| Stage 1 of a later plan (layer kept) | {np.median(stage1_later) * 1e3:.2f} | {np.max(stage1_later) * 1e3:.2f} |")


if __name__ == "__main__":
    main()
