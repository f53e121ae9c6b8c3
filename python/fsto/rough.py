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
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from fsto._core import (
    DEFAULT_GOAL_WEIGHT,
    DEFAULT_MAX_MEMORY_BYTES,
    Grid,
    MoveSet,
    Occupancy,
    SearchResult,
    StaticLayer,
    rasterize,
    rasterize_static,
    search,
)
from fsto.errors import StartBlockedError, is_count, is_number, require, shown
from fsto.model import FloatArray, Scenario, State, lengths

# Stage 1's move sets: the paper's forward moves along +x, the eight neighbours and waiting, and
# the forward moves turned towards the goal.
MOVE_SETS = ("forward", "omni", "toward_goal")
Moves = Literal["forward", "omni", "toward_goal"]


@dataclass(frozen=True)
class SearchSettings:
    """Resolution and rules of Stage 1; the defaults are the paper's 1 m x 1 m x 1 s grid.

    ``start_wait``: time layers the path waits at the start before its first move. ``None`` derives
    it from the start state (:func:`start_wait_layers`): a vehicle at rest cannot follow a move from
    t = 0, and a path that outruns it is a poor warm start. The wait itself is checked exactly (the
    covering circle at rest against the true obstacle trajectories) instead of in the grid. When
    the search is stuck right after the start, it runs again with the wait one layer longer, up to
    ``max_extra_wait`` seconds more, as long as the waiting vehicle stays clear.

    ``check_wait``: off, the path may wait at the start through instants at which an obstacle
    reaches the vehicle at rest there, and a layer from which the start cannot be left makes the
    search try the next one. Stage 2 can often dodge such an obstacle by backing off or edging
    aside, which no grid path expresses at a start on the map's edge: the planner's hold retry
    (:attr:`fsto.PlannerSettings.retry_hold`, with :func:`start_hold_layers`) turns it off.

    ``moves``: "toward_goal" (the paper's four moves turned to the grid direction nearest the
    start-to-goal direction; along +x the paper's own), "forward" (the paper's, along +x whatever
    the goal) or "omni" (the eight neighbours and waiting).

    ``point_fallback``: when the swept search finds no path, the planner searches again with the
    paper's point test. The swept occupancy is conservative, so it blocks gaps the vehicle can
    still pass; a rough path is only Stage 2's warm start, and the verifier, not Stage 1, decides
    whether the trajectory is safe.
    """

    dx: float = 1.0
    dy: float = 1.0
    dt: float = 1.0
    moves: Moves = "toward_goal"
    mode: Literal["swept", "point"] = "swept"
    goal_weight: float = DEFAULT_GOAL_WEIGHT
    samples_per_step: int = 2
    max_expansions: int | None = None
    max_memory_bytes: int = DEFAULT_MAX_MEMORY_BYTES
    node_point: Literal["centre", "rear_axle"] = "centre"
    start_wait: int | None = None
    max_extra_wait: float = 10.0
    check_wait: bool = True
    point_fallback: bool = True

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, expected: str) -> None:
            require(ok, f"SearchSettings.{name}", f"must be {expected}, got {shown(getattr(self, name))}")

        for name in ("dx", "dy", "dt"):
            check(name, is_number(getattr(self, name)) and getattr(self, name) > 0, "a finite number > 0")
        check("moves", self.moves in MOVE_SETS, " or ".join(repr(name) for name in MOVE_SETS))
        check("mode", self.mode in ("swept", "point"), "'swept' or 'point'")
        check("goal_weight", is_number(self.goal_weight) and self.goal_weight >= 0, "a finite number >= 0")
        check("samples_per_step", is_count(self.samples_per_step, 1), "an integer >= 1")
        check("max_expansions", self.max_expansions is None or is_count(self.max_expansions, 0), "None or an integer >= 0")
        check("max_memory_bytes", is_count(self.max_memory_bytes, 1), "an integer >= 1")
        check("node_point", self.node_point in ("centre", "rear_axle"), "'centre' or 'rear_axle'")
        check("start_wait", self.start_wait is None or is_count(self.start_wait, 0), "None or an integer >= 0 (time layers)")
        check("max_extra_wait", is_number(self.max_extra_wait) and self.max_extra_wait >= 0, "a finite number >= 0 (s)")
        for name in ("check_wait", "point_fallback"):
            check(name, isinstance(getattr(self, name), bool), "True or False")

    def move_set(self, toward: tuple[float, float] = (1.0, 0.0)) -> MoveSet:
        """The moves; ``toward`` (a vector from the start to the goal) turns "toward_goal"."""
        if self.moves == "forward":
            return MoveSet.forward()
        if self.moves == "omni":
            return MoveSet.omni()
        return toward_goal_moves(*toward)


# The eight grid directions, counter-clockwise from +x.
_DIRECTIONS = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


def toward_goal_moves(dx: float, dy: float) -> MoveSet:
    """The paper's forward moves turned to the grid direction nearest (dx, dy): straight on, the
    two directions 45 degrees either side, and waiting, in the paper's order. Along +x they are the
    paper's own moves; a zero vector counts as +x."""
    octant = round(math.atan2(dy, dx) / (math.pi / 4)) % 8 if (dx or dy) else 0
    ahead, right, left = _DIRECTIONS[octant], _DIRECTIONS[(octant - 1) % 8], _DIRECTIONS[(octant + 1) % 8]
    return MoveSet([right, left, ahead, (0, 0)])


def scenario_moves(scenario: Scenario, settings: SearchSettings) -> MoveSet:
    """The moves of a search of ``scenario``: ``settings.move_set`` turned towards its goal."""
    start, goal = searched_point(scenario, settings, scenario.start), searched_point(scenario, settings, scenario.goal)
    return settings.move_set((goal[0] - start[0], goal[1] - start[1]))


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
    return state.centre(scenario.vehicle.centre_offset)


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
    return Grid(
        x_min, x_max, y_min, y_max, scenario.horizon, settings.dx, settings.dy, settings.dt, max_memory_bytes=settings.max_memory_bytes
    )


def obstacle_samples(scenario: Scenario, grid: Grid, samples_per_step: int) -> tuple[FloatArray, FloatArray, list[float]]:
    """Shared sample times, positions (obstacles, times, 2) and radii grown by each trajectory's
    bound on its distance from the sampled polyline (:meth:`fsto.Bezier.chord_errors`). The
    instants where an obstacle's motion is not smooth (a Bézier's ``duration``, waypoint times)
    are samples too, unless there are more of them than regular samples: the bound then covers
    them, only looser."""
    step = grid.dt / max(1, samples_per_step)
    times = np.linspace(0.0, grid.horizon, round(grid.horizon / step) + 1)
    breakpoints = np.concatenate([np.empty(0), *(o.trajectory.breakpoints() for o in scenario.obstacles)])
    breakpoints = breakpoints[(breakpoints > 0.0) & (breakpoints < grid.horizon)]
    if len(breakpoints) <= len(times):
        spacing = float(times[1] - times[0])
        times = np.union1d(times, breakpoints)
        # Every obstacle is smooth between samples: its chord error is its acceleration's.
        radii = [o.radius + bound * spacing**2 / 8.0 for o, bound in zip(scenario.obstacles, scenario.obstacle_acceleration_bounds())]
    else:
        errors = scenario.obstacle_chord_errors(times[:-1], times[1:]).max(axis=1, initial=0.0)
        radii = [o.radius + float(error) for o, error in zip(scenario.obstacles, errors)]
    return times, scenario.obstacle_positions(times), radii


def start_wait_layers(scenario: Scenario, settings: SearchSettings) -> int:
    """Layers to wait so that a path leaving the start at the straight move's speed ``u`` never
    runs ahead of the vehicle accelerating from its start speed at ``a_max``: the vehicle needs
    ``(u - v0) / a_max`` seconds to reach ``u`` and covers ``(u^2 - v0^2) / (2 a_max)`` meanwhile."""
    if settings.start_wait is not None:
        return settings.start_wait
    vehicle, v0 = scenario.vehicle, abs(scenario.start.v)
    speed = min(vehicle.v_max, settings.dx / settings.dt)
    if v0 >= speed:
        return 0
    catch_up = (speed - v0) / vehicle.a_max - (speed**2 - v0**2) / (2 * vehicle.a_max * speed)
    return max(0, math.ceil(catch_up / settings.dt - 1e-9))


def _start_circle(scenario: Scenario, settings: SearchSettings) -> tuple[FloatArray, float]:
    """Where the grid's start node puts the covering circle's centre, and by how much the circle
    grows to cover G from that point (a rear-axle node leaves the heading open)."""
    inflation = scenario.vehicle.centre_offset if settings.node_point == "rear_axle" else 0.0
    return np.array(searched_point(scenario, settings, scenario.start)), inflation


def start_hold_layers(scenario: Scenario, settings: SearchSettings, step: float = 0.02, max_samples: int = 20_000) -> int:
    """The first layer after the first time an obstacle reaches the vehicle at rest at the start,
    from which a path that holds there through it may leave; 0 when no obstacle reaches it, or
    when one stays on it until the horizon, so that holding cannot help. Samples are ``step``
    apart, wider where the horizon would need more than ``max_samples``: the hit test stays a
    bound, only looser."""
    if not scenario.obstacles:
        return 0
    here, inflation = _start_circle(scenario, settings)
    times = np.linspace(0.0, scenario.horizon, min(max_samples, max(2, math.ceil(scenario.horizon / step) + 1)))
    still = np.broadcast_to(here, (1, len(times), 2))
    hit = clearance_profile(scenario, times, still, inflation)[0] < 0.0
    if not hit.any():
        return 0
    first = int(np.argmax(hit))
    free = np.flatnonzero(~hit[first:])
    if not len(free):
        return 0
    return math.ceil(float(times[first + free[0]]) / settings.dt - 1e-9)


def clearance_profile(
    scenario: Scenario, times: FloatArray, centres: FloatArray, inflation: float = 0.0, positions: FloatArray | None = None
) -> FloatArray:
    """Lower bounds (motions, samples) on the clearance between the covering circle (radius grown
    by ``inflation``) and every obstacle on its true trajectory within half a sample step of each
    sample, for candidate motions of the circle's centre: ``centres`` (motions, samples, 2) at
    ``times``, linear in between. Each is the sampled clearance less the most the gap can close in
    half a step. ``positions`` are the obstacles' at ``times`` when already known."""
    if not scenario.obstacles:
        return np.full(centres.shape[:2], math.inf)
    step = float(np.diff(times).max())
    ego_speed = lengths(np.diff(centres, axis=1)).max(axis=1) / step
    if positions is None:
        positions = scenario.obstacle_positions(times)
    speeds = scenario.obstacle_speed_bounds()
    radii = scenario.obstacle_radii() + scenario.vehicle.radius + inflation
    gaps = lengths(centres[:, None] - positions[None])
    bounds: FloatArray = (gaps - ((speeds[None] + ego_speed[:, None]) * step / 2.0 + radii[None])[..., None]).min(axis=1)
    return bounds


def clearance_bounds(
    scenario: Scenario, times: FloatArray, centres: FloatArray, inflation: float = 0.0, positions: FloatArray | None = None
) -> FloatArray:
    """The least of :func:`clearance_profile` over each motion: a lower bound on its clearance."""
    bounds: FloatArray = clearance_profile(scenario, times, centres, inflation, positions).min(axis=1)
    return bounds


@dataclass(frozen=True)
class Blocked:
    """Stage 1 found no way out of the start; ``reason`` says why."""

    reason: str


def start_moves(scenario: Scenario, settings: SearchSettings, grid: Grid, wait: int, step: float = 0.02) -> list[bool] | Blocked:
    """Checks exactly what the grid would only bound: the wait at the start until layer ``wait``
    and the first half of each move out of it. Returns which moves may leave, or
    :class:`Blocked` when the wait itself is hit (unless ``settings.check_wait`` is off) or no
    move may leave."""
    here, inflation = _start_circle(scenario, settings)
    until = float(grid.ts()[wait])
    checked = wait > 0 and settings.check_wait
    waiting = np.linspace(0.0, until, max(2, math.ceil(until / step) + 1)) if checked else np.empty(0)
    half = np.linspace(0.0, 0.5, max(2, math.ceil(0.5 * grid.dt / step) + 1))
    leaving = until + half * grid.dt
    # One evaluation of the obstacle paths serves both checks.
    positions = scenario.obstacle_positions(np.concatenate([waiting, leaving]))
    if checked:
        still = np.broadcast_to(here, (1, len(waiting), 2))
        if clearance_bounds(scenario, waiting, still, inflation, positions[:, : len(waiting)])[0] < 0.0:
            return Blocked(f"an obstacle reaches the vehicle waiting at the start before t = {until:g} s")
    offsets = np.array([[di * grid.dx, dj * grid.dy] for di, dj in scenario_moves(scenario, settings).steps])
    centres = here + half[None, :, None] * offsets[:, None, :]
    bounds = clearance_bounds(scenario, leaving, centres, inflation, positions[:, len(waiting) :])
    if scenario.static:
        # Static geometry is in the grid, but the start node is vouched for here: a move may not
        # take the covering circle closer into a wall than it stands at the start.
        walls = scenario.static.least_distance(centres[..., 0], centres[..., 1]) - scenario.vehicle.radius - inflation
        bounds = np.minimum(bounds, np.where(walls.min(axis=1) >= np.minimum(walls[:, 0], 0.0), np.inf, -1.0))
    allowed = [bool(ok) for ok in bounds >= 0.0]
    if not any(allowed):
        return Blocked(f"every move out of the start is hit by an obstacle just after t = {until:g} s")
    return allowed


# Static layers kept per scene (per grid, ego, moves and mode): a service planning in one scene
# from a few starts reuses them; beyond, the oldest goes.
STATIC_LAYERS_KEPT = 16


def static_layer(scenario: Scenario, grid: Grid, settings: SearchSettings) -> StaticLayer | None:
    """The scenario's static geometry rasterized for ``grid``'s x-y nodes, once per scene: kept in
    the scenario's :class:`fsto.StaticGeometry`, which a replanner's scenarios share."""
    geometry = scenario.static
    if not geometry:
        return None
    moves = scenario_moves(scenario, settings)
    offset = scenario.vehicle.centre_offset if settings.node_point == "rear_axle" else 0.0
    key = (grid.x_min, grid.nx, grid.dx, grid.y_min, grid.ny, grid.dy, scenario.vehicle.radius, offset, tuple(moves.steps), settings.mode)
    cache = geometry._rasters
    layer = cache.get(key)
    if layer is None:
        vertices, counts = geometry.flat_vertices()
        layer = rasterize_static(
            grid, vertices, counts, ego_radius=scenario.vehicle.radius, ego_offset=offset, moves=moves, mode=settings.mode
        )
        while len(cache) >= STATIC_LAYERS_KEPT:
            cache.pop(next(iter(cache)), None)
        cache[key] = layer
    return layer


def occupancy_of(
    scenario: Scenario, settings: SearchSettings = SearchSettings(), reachable_from: tuple[float, float] | None = None
) -> Occupancy:
    """The scenario's occupancy, its static geometry in every layer; with ``reachable_from``, only
    of the nodes a search from there can reach (all others read as occupied), which is all a
    search from there needs."""
    grid = grid_of(scenario, settings)
    times, positions, radii = obstacle_samples(scenario, grid, settings.samples_per_step)
    return rasterize(
        grid,
        times,
        positions[..., 0],
        positions[..., 1],
        radii,
        ego_radius=scenario.vehicle.radius,
        ego_offset=scenario.vehicle.centre_offset if settings.node_point == "rear_axle" else 0.0,
        moves=scenario_moves(scenario, settings),
        mode=settings.mode,
        reachable_from=reachable_from,
        static_layer=static_layer(scenario, grid, settings),
    )


def rough_plan(scenario: Scenario, settings: SearchSettings = SearchSettings(), time_limit_s: float | None = None) -> RoughPlan:
    """Runs Stage 1. Raises :class:`fsto.StartBlockedError` when an obstacle reaches the vehicle
    during its wait at the start or every move out of it (with ``check_wait`` off, when no layer
    of the hold lets the vehicle leave). With ``time_limit_s`` the search stops
    with ``TIME_LIMIT`` once that much time has passed since the call."""
    plan = plan_rough(scenario, settings, time_limit_s)
    if isinstance(plan, Blocked):
        raise StartBlockedError(plan.reason)
    return plan


def plan_rough(scenario: Scenario, settings: SearchSettings = SearchSettings(), time_limit_s: float | None = None) -> RoughPlan | Blocked:
    """:func:`rough_plan`, with a blocked start as a value instead of an exception."""
    began = time.perf_counter()
    start, goal = searched_point(scenario, settings, scenario.start), searched_point(scenario, settings, scenario.goal)
    occupancy = occupancy_of(scenario, settings, reachable_from=start)
    grid = occupancy.grid
    first = min(start_wait_layers(scenario, settings), grid.nt - 1)
    last = first if settings.mode == "point" else min(grid.nt - 1, first + math.floor(settings.max_extra_wait / grid.dt + 1e-9))
    result: SearchResult | None = None
    blocked = ""
    for wait in range(first, last + 1):
        left = None if time_limit_s is None else max(0.0, time_limit_s - (time.perf_counter() - began))
        # The paper's point mode keeps its own start test; the swept grid's is conservative for
        # any move at once, so the start is checked exactly, move by move.
        allowed = start_moves(scenario, settings, grid, wait) if settings.mode == "swept" else None
        if isinstance(allowed, Blocked):
            if not settings.check_wait:
                blocked = allowed.reason
                continue  # holding through: leave from a later layer
            if result is None:
                return allowed
            break  # waiting longer runs into an obstacle: the last search stands
        try:
            result = search(
                occupancy,
                scenario_moves(scenario, settings),
                start,
                goal,
                goal_weight=settings.goal_weight,
                max_expansions=settings.max_expansions,
                start_layer=wait,
                start_moves=allowed,
                time_limit_s=left,
            )
        except StartBlockedError as err:  # the core's own test of the start node (point mode)
            return Blocked(str(err))
        # Stuck right after the start: an obstacle beside it may pass if the vehicle waits longer.
        if result.found or result.deepest_layer > wait + 1:
            break
    if result is None:
        held = f"from t = {grid.ts()[first]:g} s to {grid.ts()[last]:g} s"
        return Blocked(f"holding at the start {held}, the vehicle can leave it from no layer ({blocked})")
    return RoughPlan(grid, occupancy, result, settings.node_point)
