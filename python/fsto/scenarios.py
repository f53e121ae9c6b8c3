"""Seeded generators of the paper's scenarios (Section V). Same seed, same scenario everywhere:
only numpy's ``default_rng`` (PCG64) draws, in a fixed order."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from fsto.errors import shown
from fsto.geometry import OccupancyMap, Polygon, StaticGeometry
from fsto.model import Bezier, FloatArray, MapBounds, Obstacle, Scenario, State, Vehicle, Waypoints

if TYPE_CHECKING:
    from fsto.fleet import Fleet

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


WAREHOUSE_WIDTH, WAREHOUSE_HEIGHT, WAREHOUSE_HORIZON = 60.0, 40.0, 60.0
WAREHOUSE_RESOLUTION = 0.5
# Shelf rows: blocks between these x, rows of this depth every SHELF_PITCH metres from SHELF_FIRST
# up; the aisles between them are SHELF_PITCH - SHELF_DEPTH wide.
SHELF_BLOCKS = ((8.0, 26.0), (34.0, 52.0))
SHELF_FIRST, SHELF_PITCH, SHELF_DEPTH, SHELF_ROWS = 7.5, 8.0, 1.0, 4
# The AGV of the warehouse family: Table I's body, covered by its smallest circle and by three
# discs, so that it fits the aisles.
WAREHOUSE_VEHICLE = Vehicle(radius=1.6, discs=3)


def warehouse_lanes() -> tuple[list[float], list[float]]:
    """The centre lines of the warehouse's aisles (y of each horizontal lane) and cross aisles (x
    of each vertical lane): where movers walk and where starts and goals lie."""
    ys = [SHELF_FIRST - (SHELF_PITCH - SHELF_DEPTH) / 2 + SHELF_PITCH * i for i in range(SHELF_ROWS + 1)]
    xs = [4.0, 30.0, 56.0]
    return ys, xs


def warehouse_static(seed: int) -> StaticGeometry:
    """The warehouse's static geometry: its shelf rows as polygons, and a map image at
    ``WAREHOUSE_RESOLUTION`` of its outer walls (one cell thick) and of pillars, a 1 m square at
    the outer end of each shelf row, three of them left out at random."""
    rng = np.random.default_rng(seed)
    shelves = tuple(
        Polygon.box(x0, SHELF_FIRST + SHELF_PITCH * row, x1, SHELF_FIRST + SHELF_PITCH * row + SHELF_DEPTH)
        for x0, x1 in SHELF_BLOCKS
        for row in range(SHELF_ROWS)
    )
    res = WAREHOUSE_RESOLUTION
    columns, rows = round(WAREHOUSE_WIDTH / res), round(WAREHOUSE_HEIGHT / res)
    cells = np.zeros((rows, columns), dtype=bool)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = True
    pillars = [(x, SHELF_FIRST + SHELF_PITCH * row) for row in range(SHELF_ROWS) for x in (7.0, 52.0)]
    for index in sorted(rng.choice(len(pillars), size=len(pillars) - 3, replace=False)):
        x, y = pillars[index]
        column, row = round(x / res), rows - round(y / res) - 2
        cells[row : row + 2, column : column + 2] = True
    return StaticGeometry(shelves, (OccupancyMap(cells, res),))


def _lane_route(rng: np.random.Generator, speed: float, horizon: float) -> Waypoints:
    """A mover's route: from a random junction of the lanes, lane to lane at ``speed``, turning at
    random junctions, until the horizon."""
    ys, xs = warehouse_lanes()
    x, y = float(rng.choice(xs)), float(rng.choice(ys))
    t, points = 0.0, [(0.0, x, y)]
    along_x = bool(rng.integers(2))
    while t < horizon:
        if along_x:
            target = float(rng.choice([value for value in xs if value != x]))
            length, x = abs(target - x), target
        else:
            target = float(rng.choice([value for value in ys if value != y]))
            length, y = abs(target - y), target
        t += length / speed
        points.append((t, x, y))
        along_x = not along_x
    times, px, py = zip(*points, strict=True)
    return Waypoints(np.array(times), np.array(px), np.array(py))


def warehouse_case(n_obstacles: int, seed: int, vehicle: Vehicle | None = None, motion_scale: float = 1.0) -> Scenario:
    """A case of the warehouse family: a 60 m x 40 m hall (:func:`warehouse_static`: shelf rows as
    polygons, walls and pillars as a map image), t_f = 60 s, the start and the goal on aisle or
    cross-aisle centre lines 15 m to 40 m apart, each heading along its lane, and ``n_obstacles``
    movers on the lanes (:func:`_lane_route`): pedestrians (radius 0.3 m to 0.4 m, 0.5 m/s to
    1.2 m/s) and, every third, vehicles (0.8 m to 1.0 m, 0.5 m/s to 1 m/s).

    Draws, in order: the static geometry's pillars (``seed``), then the start and the goal (lane,
    then position along it) until they are 15 m to 40 m apart, then each mover (kind's radius,
    speed, route), drawn again while it comes within 1 m of the vehicle at rest at the start in
    the first ``EARLY_S`` seconds, as in :func:`any_direction_case`. ``motion_scale`` divides the
    movers' speeds."""
    if n_obstacles < 0:
        raise ValueError(f"n_obstacles must be >= 0, got {shown(n_obstacles)}")
    vehicle = vehicle or WAREHOUSE_VEHICLE
    static = warehouse_static(seed)
    rng = np.random.default_rng(seed + 1_000_003)
    while True:
        start, goal = _lane_pose(rng, vehicle), _lane_pose(rng, vehicle)
        if 15.0 <= math.hypot(goal.x - start.x, goal.y - start.y) <= 40.0:
            break
    obstacles = _movers(rng, n_obstacles, np.array([start.centre(vehicle.centre_offset)]), vehicle.radius, motion_scale)
    bounds = MapBounds(0.0, WAREHOUSE_WIDTH, 0.0, WAREHOUSE_HEIGHT)
    return Scenario(bounds, WAREHOUSE_HORIZON, start, goal, obstacles, vehicle, static)


def _lane_pose(rng: np.random.Generator, vehicle: Vehicle) -> State:
    """A pose with G on a lane's centre line, heading along it: an aisle (seven times in ten) or a
    cross aisle, then the position along it, then the direction."""
    ys, xs = warehouse_lanes()
    if rng.uniform() < 0.7:  # an aisle, along x
        y, x = float(rng.choice(ys)), float(rng.uniform(8.0, 52.0))
        theta = 0.0 if rng.integers(2) else math.pi
    else:  # a cross aisle, along y
        x, y = float(rng.choice(xs)), float(rng.uniform(5.0, 35.0))
        theta = math.pi / 2 if rng.integers(2) else -math.pi / 2
    # P sits behind G: the pose puts G on the lane.
    return State(x - vehicle.centre_offset * math.cos(theta), y - vehicle.centre_offset * math.sin(theta), theta)


def _movers(rng: np.random.Generator, count: int, centres: FloatArray, radius: float, motion_scale: float) -> tuple[Obstacle, ...]:
    """``count`` movers on the lanes (:func:`_lane_route`), each drawn again while it comes within
    1 m of a vehicle (covering ``radius``) at rest at one of ``centres`` in the first ``EARLY_S``
    seconds: pedestrians, and every third a vehicle."""
    early = np.linspace(0.0, EARLY_S, 51)
    obstacles: list[Obstacle] = []
    while len(obstacles) < count:
        if len(obstacles) % 3 == 2:
            size, speed = float(rng.uniform(0.8, 1.0)), float(rng.uniform(0.5, 1.0))
        else:
            size, speed = float(rng.uniform(0.3, 0.4)), float(rng.uniform(0.5, 1.2))
        route = _lane_route(rng, speed / motion_scale, WAREHOUSE_HORIZON)
        gaps = np.linalg.norm(route.positions(early)[None] - centres[:, None], axis=2)
        if gaps.min() > radius + size + 1.0:
            obstacles.append(Obstacle(size, route))
    return tuple(obstacles)


# Vehicles of a warehouse fleet stand and park at least this far apart (between their centres G):
# two covering circles and room to pass.
FLEET_SPACING = 2 * WAREHOUSE_VEHICLE.radius + 1.3


def warehouse_fleet(n_vehicles: int, n_obstacles: int, seed: int, vehicle: Vehicle | None = None) -> Fleet:
    """A fleet in the warehouse of :func:`warehouse_case`: ``n_vehicles`` AGVs, each with its start
    and goal drawn as that case's (lane poses 15 m to 40 m apart), every start and every goal at
    least ``FLEET_SPACING`` from the other vehicles' starts and goals, and ``n_obstacles`` external
    movers kept off every start in the first seconds. Draws: the pillars (``seed``), then each
    vehicle's start and goal in turn, then the movers."""
    from fsto.fleet import Fleet, FleetVehicle

    if n_vehicles < 1 or n_obstacles < 0:
        raise ValueError(f"needs n_vehicles >= 1 and n_obstacles >= 0, got {shown(n_vehicles)} and {shown(n_obstacles)}")
    vehicle = vehicle or WAREHOUSE_VEHICLE
    static = warehouse_static(seed)
    rng = np.random.default_rng(seed + 2_000_003)
    members: list[FleetVehicle] = []
    taken: list[tuple[float, float]] = []
    for _ in range(n_vehicles):
        for _attempt in range(10_000):
            start, goal = _lane_pose(rng, vehicle), _lane_pose(rng, vehicle)
            ends = (start.centre(vehicle.centre_offset), goal.centre(vehicle.centre_offset))
            apart = all(math.dist(end, other) >= FLEET_SPACING for end in ends for other in taken)
            if apart and 15.0 <= math.hypot(goal.x - start.x, goal.y - start.y) <= 40.0 and math.dist(*ends) >= FLEET_SPACING:
                break
        else:
            raise ValueError(f"{n_vehicles} vehicles do not fit the warehouse {FLEET_SPACING:g} m apart")
        members.append(FleetVehicle(start, goal, vehicle))
        taken.extend(ends)
    centres = np.array([member.start.centre(vehicle.centre_offset) for member in members])
    obstacles = _movers(rng, n_obstacles, centres, vehicle.radius, 1.0)
    return Fleet(MapBounds(0.0, WAREHOUSE_WIDTH, 0.0, WAREHOUSE_HEIGHT), WAREHOUSE_HORIZON, tuple(members), obstacles, static)


# The seeded case families the bench plans, by name: each maps (N_obs, seed, vehicle,
# motion_scale) to a scenario.
FAMILIES: dict[str, Callable[[int, int, Vehicle | None, float], Scenario]] = {
    "table2": table2_case,
    "any_direction": any_direction_case,
    "big_scene": big_scene_case,
    "warehouse": warehouse_case,
}
