"""Random Stage 1 cases shared by the oracle and safety tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

import fsto
from reference import RefGrid

MOVE_SETS = {"forward": fsto.MoveSet.forward().steps, "omni": fsto.MoveSet.omni().steps}


@dataclass(frozen=True)
class Case:
    bounds: tuple[float, float, float, float, float]
    resolution: tuple[float, float, float]
    times: list[float]
    obstacle_x: list[list[float]]
    obstacle_y: list[list[float]]
    radii: list[float]
    ego_radius: float
    ego_offset: float
    moves: str
    mode: str
    start_node: tuple[int, int]
    goal: tuple[float, float]
    goal_weight: float
    start_layer: int = 0

    def grid(self) -> fsto.Grid:
        return fsto.Grid(*self.bounds, *self.resolution)

    def ref_grid(self) -> RefGrid:
        return RefGrid.of(*self.bounds, *self.resolution)

    def move_set(self) -> fsto.MoveSet:
        return fsto.MoveSet(MOVE_SETS[self.moves])

    def start(self) -> tuple[float, float]:
        grid = self.grid()
        return float(grid.xs()[self.start_node[0]]), float(grid.ys()[self.start_node[1]])

    def rasterize(self, reachable_from: tuple[float, float] | None = None) -> fsto.Occupancy:
        shape = (len(self.radii), len(self.times))
        return fsto.rasterize(
            self.grid(),
            self.times,
            np.reshape(self.obstacle_x, shape),
            np.reshape(self.obstacle_y, shape),
            self.radii,
            ego_radius=self.ego_radius,
            ego_offset=self.ego_offset,
            moves=self.move_set(),
            mode=self.mode,
            reachable_from=reachable_from,
        )


coordinate = st.floats(-3.0, 3.0)


@st.composite
def cases(draw: st.DrawFn, max_obstacles: int = 4, modes: tuple[str, ...] = ("swept", "point")) -> Case:
    x_min, y_min = draw(coordinate), draw(coordinate)
    width, height, horizon = draw(st.floats(2.0, 12.0)), draw(st.floats(1.0, 6.0)), draw(st.floats(1.0, 10.0))
    resolution = (draw(st.floats(0.4, 2.0)), draw(st.floats(0.4, 2.0)), draw(st.floats(0.3, 2.0)))
    samples = draw(st.lists(st.floats(-1.0, horizon + 1.0), min_size=1, max_size=6, unique=True).map(sorted))
    count = draw(st.integers(0, max_obstacles))
    x_range = st.floats(x_min - 2.0, x_min + width + 2.0)
    y_range = st.floats(y_min - 2.0, y_min + height + 2.0)
    obstacle_x = [draw(st.lists(x_range, min_size=len(samples), max_size=len(samples))) for _ in range(count)]
    obstacle_y = [draw(st.lists(y_range, min_size=len(samples), max_size=len(samples))) for _ in range(count)]
    bounds = (x_min, x_min + width, y_min, y_min + height, horizon)
    grid = RefGrid.of(*bounds, *resolution)
    return Case(
        bounds=bounds,
        resolution=resolution,
        times=samples,
        obstacle_x=obstacle_x,
        obstacle_y=obstacle_y,
        radii=draw(st.lists(st.floats(0.0, 1.5), min_size=count, max_size=count)),
        ego_radius=draw(st.floats(0.0, 1.5)),
        ego_offset=draw(st.sampled_from([0.0, 0.3])),
        moves=draw(st.sampled_from(sorted(MOVE_SETS))),
        mode=draw(st.sampled_from(modes)),
        start_node=(draw(st.integers(0, grid.x.count - 1)), draw(st.integers(0, grid.y.count - 1))),
        goal=(draw(st.floats(x_min - 5.0, x_min + width + 5.0)), draw(st.floats(y_min - 5.0, y_min + height + 5.0))),
        goal_weight=draw(st.sampled_from([0.0, 0.5, 1.0, 2.0, 10.0])),
        start_layer=draw(st.sampled_from([0, 0, 1, grid.t.count - 1])),
    )
