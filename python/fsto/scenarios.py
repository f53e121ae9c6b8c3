"""Seeded generators of the paper's scenarios (Section V). Same seed, same scenario everywhere:
only numpy's ``default_rng`` (PCG64) draws, in a fixed order."""

from __future__ import annotations

import math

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
