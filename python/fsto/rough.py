"""Stage 1 on a scenario: sample the obstacles, rasterize them into the grid, run the 3D A*.

Grid nodes stand for the covering circle's centre G by default (``node_point="centre"``): the
collision constraint (2) is about G, so the occupancy needs no inflation for the heading, and the
grid is shifted so that G at the start is a node. With ``node_point="rear_axle"`` nodes stand for
P and G may lie anywhere within ``vehicle.centre_offset`` of a node, which the occupancy covers by
inflating every obstacle by that offset. Obstacles are sampled ``samples_per_step`` times per time
step and their radius grows by the trajectory's bound on its distance from the sampled polyline.
A path through free nodes of the swept occupancy therefore keeps the covering circle clear of
every true obstacle trajectory in continuous time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from fsto._core import DEFAULT_GOAL_WEIGHT, DEFAULT_MAX_MEMORY_BYTES, Grid, MoveSet, Occupancy, SearchResult, rasterize, search
from fsto.model import FloatArray, Scenario, State


@dataclass(frozen=True)
class SearchSettings:
    """Resolution and rules of Stage 1; the defaults are the paper's 1 m x 1 m x 1 s grid."""

    dx: float = 1.0
    dy: float = 1.0
    dt: float = 1.0
    moves: Literal["forward", "omni"] = "forward"
    mode: Literal["swept", "point"] = "swept"
    goal_weight: float = DEFAULT_GOAL_WEIGHT
    samples_per_step: int = 2
    max_expansions: int | None = None
    max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES
    node_point: Literal["centre", "rear_axle"] = "centre"

    def move_set(self) -> MoveSet:
        return MoveSet.forward() if self.moves == "forward" else MoveSet.omni()


@dataclass(frozen=True)
class RoughPlan:
    """The grid, its occupancy and the search result; ``point`` says which point of the vehicle
    the path's positions are ("centre": G, "rear_axle": P)."""

    grid: Grid
    occupancy: Occupancy
    result: SearchResult
    point: str


def searched_point(scenario: Scenario, settings: SearchSettings, state: State) -> tuple[float, float]:
    """Where ``state`` puts the point that grid nodes stand for."""
    if settings.node_point == "rear_axle":
        return state.x, state.y
    offset = scenario.vehicle.centre_offset
    return state.x + offset * math.cos(state.theta), state.y + offset * math.sin(state.theta)


def _aligned_axis(low: float, high: float, step: float, anchor: float) -> tuple[float, float]:
    """The largest sub-range of [low, high] whose nodes, ``step`` apart, include ``anchor``."""
    first = anchor - math.floor((anchor - low) / step + 1e-9) * step
    last = first + math.floor((high - first) / step + 1e-9) * step
    return (first, last) if low <= anchor <= high and last > first else (low, high)


def grid_of(scenario: Scenario, settings: SearchSettings) -> Grid:
    bounds = scenario.map
    x0, y0 = searched_point(scenario, settings, scenario.start)
    x_min, x_max = _aligned_axis(bounds.x_min, bounds.x_max, settings.dx, x0)
    y_min, y_max = _aligned_axis(bounds.y_min, bounds.y_max, settings.dy, y0)
    return Grid(x_min, x_max, y_min, y_max, scenario.horizon, settings.dx, settings.dy, settings.dt, max_memory_bytes=settings.max_memory_bytes)


def obstacle_samples(scenario: Scenario, grid: Grid, samples_per_step: int) -> tuple[FloatArray, FloatArray, list[float]]:
    """Shared sample times, positions (obstacles, times, 2) and radii grown by each trajectory's
    distance bound from its sampled polyline."""
    step = grid.dt / max(1, samples_per_step)
    times = np.linspace(0.0, grid.horizon, round(grid.horizon / step) + 1)
    radii = [o.radius + o.trajectory.interpolation_error(float(times[1] - times[0])) for o in scenario.obstacles]
    return times, scenario.obstacle_positions(times), radii


def occupancy_of(scenario: Scenario, settings: SearchSettings = SearchSettings()) -> Occupancy:
    grid = grid_of(scenario, settings)
    times, positions, radii = obstacle_samples(scenario, grid, settings.samples_per_step)
    return rasterize(
        grid, times, positions[..., 0], positions[..., 1], radii,
        ego_radius=scenario.vehicle.radius,
        ego_offset=scenario.vehicle.centre_offset if settings.node_point == "rear_axle" else 0.0,
        moves=settings.move_set(), mode=settings.mode,
    )


def rough_plan(scenario: Scenario, settings: SearchSettings = SearchSettings()) -> RoughPlan:
    """Runs Stage 1. Raises :class:`fsto.StartBlockedError` when the start is covered at t = 0."""
    occupancy = occupancy_of(scenario, settings)
    result = search(
        occupancy, settings.move_set(), searched_point(scenario, settings, scenario.start),
        searched_point(scenario, settings, scenario.goal),
        goal_weight=settings.goal_weight, max_expansions=settings.max_expansions,
    )
    return RoughPlan(occupancy.grid, occupancy, result, settings.node_point)
