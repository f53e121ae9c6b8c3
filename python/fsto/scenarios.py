"""Seeded generators of the paper's scenarios (Section V). Same seed, same scenario everywhere:
only numpy's ``default_rng`` (PCG64) draws, in a fixed order."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fsto.errors import shown
from fsto.model import Bezier, MapBounds, Obstacle, Scenario, State, Vehicle

PAPER_MAP = MapBounds(0.0, 40.0, 0.0, 10.0)
PAPER_HORIZON = 40.0
PAPER_START = State(0.0, 5.0)
PAPER_GOAL = State(40.0, 5.0)


def table2_case(n_obstacles: int, seed: int, vehicle: Vehicle | None = None, motion_scale: float = 1.0) -> Scenario:
    """A case of the Table II family: the Section V.A setup with ``n_obstacles`` obstacles.

    Each obstacle, in turn, draws its four cubic Bézier control points (x uniform in [0, 40],
    y uniform in [0, 10], in the order P0..P3, x before y) and then its radius uniform in
    [0.5, 1.0] m. A draw whose circle overlaps the ego's covering circle at t = 0 (centre G of the
    start configuration) is rejected and drawn again, because such a case is infeasible before the
    planner starts; nothing else is rejected.

    ``motion_scale`` stretches each obstacle's traversal of its curve to ``motion_scale * t_f``
    (1 in the paper, where every obstacle stops at t_f): with more, obstacles are still moving at
    t_f, which is what terminal safety is about.
    """
    if n_obstacles < 0:
        raise ValueError(f"n_obstacles must be >= 0, got {shown(n_obstacles)}")
    vehicle = vehicle or Vehicle()
    rng = np.random.default_rng(seed)
    low, high = (PAPER_MAP.x_min, PAPER_MAP.y_min), (PAPER_MAP.x_max, PAPER_MAP.y_max)
    centre = np.array([PAPER_START.x, PAPER_START.y]) + vehicle.centre_offset * np.array(
        [math.cos(PAPER_START.theta), math.sin(PAPER_START.theta)]
    )
    obstacles: list[Obstacle] = []
    while len(obstacles) < n_obstacles:
        points = rng.uniform(low, high, size=(4, 2))
        radius = float(rng.uniform(0.5, 1.0))
        if np.linalg.norm(points[0] - centre) > vehicle.radius + radius:
            obstacles.append(Obstacle(radius, Bezier(points, PAPER_HORIZON * motion_scale)))
    return Scenario(PAPER_MAP, PAPER_HORIZON, PAPER_START, PAPER_GOAL, tuple(obstacles), vehicle)


def paper_example(seed: int = 0, n_obstacles: int = 3) -> Scenario:
    """The Section V.A example: 40 m x 10 m, t_f = 40 s, three obstacles on random cubic Béziers."""
    return table2_case(n_obstacles, seed)


SQUARE_SIZE = 40.0
# How long no obstacle of the any-direction family comes near the start.
EARLY_S = 5.0


def any_direction_case(
    n_obstacles: int, seed: int, vehicle: Vehicle | None = None, motion_scale: float = 1.0, size: float = SQUARE_SIZE
) -> Scenario:
    """A case of the any-direction family: a ``size`` x ``size`` map, t_f = 40 s, a start anywhere
    at least 5 m from the edges with any heading, and a goal likewise at least 15 m from the start,
    among Table II's obstacles spread over the square.

    Draws, in order: the start's x, y (uniform in [5, size - 5]) and heading (uniform in
    [-pi, pi)), the goal's x, y until it lies 15 m or more from the start, then each obstacle as in
    :func:`table2_case` (four Bézier control points uniform over the map, then a radius uniform in
    [0.5, 1.0] m), drawn again while its circle comes within 1 m of the vehicle at rest at the
    start in the first ``EARLY_S`` seconds: from a start in the open, unlike Table II's at the map's
    edge, many obstacles cross the start, and one that arrives before the vehicle can get away makes
    a case no planner can solve. The goal's heading is the direction from the start to it.
    ``motion_scale`` as in :func:`table2_case`."""
    if n_obstacles < 0:
        raise ValueError(f"n_obstacles must be >= 0, got {shown(n_obstacles)}")
    vehicle = vehicle or Vehicle()
    rng = np.random.default_rng(seed)
    margin = 5.0
    x, y = rng.uniform(margin, size - margin, size=2)
    theta = float(rng.uniform(-math.pi, math.pi))
    while True:
        gx, gy = rng.uniform(margin, size - margin, size=2)
        if math.hypot(gx - x, gy - y) >= 15.0:
            break
    start = State(float(x), float(y), theta)
    goal = State(float(gx), float(gy), math.atan2(gy - y, gx - x))
    centre = np.array([x, y]) + vehicle.centre_offset * np.array([math.cos(theta), math.sin(theta)])
    obstacles: list[Obstacle] = []
    early = np.linspace(0.0, EARLY_S, 51)
    while len(obstacles) < n_obstacles:
        points = rng.uniform((0.0, 0.0), (size, size), size=(4, 2))
        radius = float(rng.uniform(0.5, 1.0))
        path = Bezier(points, PAPER_HORIZON * motion_scale)
        if np.linalg.norm(path.positions(early) - centre, axis=1).min() > vehicle.radius + radius + 1.0:
            obstacles.append(Obstacle(radius, path))
    return Scenario(MapBounds(0.0, size, 0.0, size), PAPER_HORIZON, start, goal, tuple(obstacles), vehicle)


BIG_WIDTH, BIG_HEIGHT, BIG_HORIZON = 100.0, 40.0, 120.0


def big_scene_case(
    n_obstacles: int,
    seed: int,
    vehicle: Vehicle | None = None,
    motion_scale: float = 1.0,
    width: float = BIG_WIDTH,
    height: float = BIG_HEIGHT,
    horizon: float = BIG_HORIZON,
) -> Scenario:
    """Table II grown: a ``width`` x ``height`` map (100 m x 40 m by default), a ``horizon`` of
    120 s, the start at the middle of the left edge facing +x and the goal at the middle of the
    right edge, and obstacles drawn as in :func:`table2_case` over the whole map (each traverses
    its Bézier in ``motion_scale`` horizons)."""
    if n_obstacles < 0:
        raise ValueError(f"n_obstacles must be >= 0, got {shown(n_obstacles)}")
    vehicle = vehicle or Vehicle()
    rng = np.random.default_rng(seed)
    start, goal = State(0.0, height / 2), State(width, height / 2)
    centre = np.array([start.x + vehicle.centre_offset, start.y])
    obstacles: list[Obstacle] = []
    while len(obstacles) < n_obstacles:
        points = rng.uniform((0.0, 0.0), (width, height), size=(4, 2))
        radius = float(rng.uniform(0.5, 1.0))
        if np.linalg.norm(points[0] - centre) > vehicle.radius + radius:
            obstacles.append(Obstacle(radius, Bezier(points, horizon * motion_scale)))
    return Scenario(MapBounds(0.0, width, 0.0, height), horizon, start, goal, tuple(obstacles), vehicle)


# The seeded case families the bench plans, by name: each maps (N_obs, seed, vehicle,
# motion_scale) to a scenario.
FAMILIES: dict[str, Callable[[int, int, Vehicle | None, float], Scenario]] = {
    "table2": table2_case,
    "any_direction": any_direction_case,
    "big_scene": big_scene_case,
}
