"""The independent verifier: it must catch every violation and never overstate clearance."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from brute_force import every_sample_clearance, every_sample_static_clearance, exact_motion, motion_clearance, motion_static_clearance
from fsto import Bezier, ConstantVelocity, MapBounds, Obstacle, Polygon, Scenario, State, StaticGeometry, Vehicle, Waypoints, verify
from fsto.discretization import rollout
from fsto.model import FloatArray
from fsto.motion import disc_acceleration, replay, sample_times
from fsto.scenarios import table2_case
from fsto.verify import Tolerances, disc_bows, footprint_clearance, static_clearance


def straight_drive() -> tuple[Scenario, FloatArray, FloatArray, FloatArray]:
    """One 10 s element at 1 m/s along y = 0, with a static obstacle at x = 5 beside the path."""
    scenario = Scenario(
        MapBounds(-5.0, 20.0, -5.0, 5.0),
        10.0,
        State(0.0, 0.0, v=1.0),
        State(10.0, 0.0, v=1.0),
        (Obstacle(0.5, ConstantVelocity((5.707, 0.0))),),
    )
    t = np.array([0.0, 10.0])
    states = np.array([[0.0, 0.0, 0.0, 1.0, 0.0], [10.0, 0.0, 0.0, 1.0, 0.0]])
    return scenario, t, states, np.zeros((1, 2))


def test_collision_between_nodes_is_caught() -> None:
    scenario, t, states, controls = straight_drive()
    report = verify(scenario, t, states, controls)
    # Both nodes are more than R + r = 2.5 m away, the middle of the element runs through it.
    assert report.dynamics_residual == 0.0 and report.bound_violation == 0.0 and report.drift == 0.0
    assert report.failures == ("collision",)
    assert report.min_clearance is not None and report.min_clearance_time is not None
    assert math.isclose(report.min_clearance, -2.5, abs_tol=1e-9)
    assert math.isclose(report.min_clearance_time, 5.0, abs_tol=0.02)
    assert report.certified_clearance is not None and report.certified_clearance <= report.min_clearance
    # The paper's node-only test sees nothing wrong: the nearer node is 5.707 - 0.707 - 2.5 away.
    assert report.node_clearance is not None and math.isclose(report.node_clearance, 2.5, abs_tol=1e-9)


def test_a_clearance_the_first_spacing_cannot_prove_is_certified_at_the_finer_one() -> None:
    """Accelerating at 0.5 m/s^2 along y = 0 past a parked obstacle 0.3 mm clear of the disc: it may
    stray 0.5 tau^2 / 8 from its chord, 0.6 mm at the first spacing of 0.1 s, 0.025 mm at 0.02 s."""
    vehicle = Vehicle()
    offsets, radius = vehicle.footprint()
    gap, obstacle_radius = 3e-4, 0.5
    parked = Obstacle(obstacle_radius, ConstantVelocity((offsets[0] + 0.5, radius + obstacle_radius + gap)))
    horizon, elements = 2.0, 4
    t = np.linspace(0.0, horizon, elements + 1)
    controls = np.tile([0.5, 0.0], (elements, 1))
    states = rollout(np.zeros(5), controls, horizon / elements, vehicle.wheelbase, "rk4", 64)
    scenario = Scenario(MapBounds(-5.0, 20.0, -5.0, 5.0), horizon, State(0.0, 0.0, a=0.5), State(1.0, 0.0, v=1.0), (parked,), vehicle)
    tolerances = Tolerances()
    single = verify(scenario, t, states, controls, tolerances=replace(tolerances, sample_step=tolerances.first_step))
    assert single.failures == ("collision",) and single.certified_clearance is not None
    assert gap - 0.5 * 0.1**2 / 8 - 1e-9 <= single.certified_clearance < 0.0
    report = verify(scenario, t, states, controls, tolerances=tolerances)
    assert report.passed and report.certified_clearance is not None and report.min_clearance is not None
    assert gap - 0.5 * 0.02**2 / 8 - 1e-9 <= report.certified_clearance <= gap
    assert report.samples == len(sample_times(t, tolerances.sample_step, np.array([0.0, horizon])))
    assert gap <= report.min_clearance < gap + 1e-5


def accelerating_turn(horizon: float = 4.0, elements: int = 8) -> tuple[Scenario, FloatArray, FloatArray]:
    scenario = Scenario(MapBounds(-50.0, 50.0, -50.0, 50.0), horizon, State(0.0, 0.0), State(3.0, 0.0))
    return scenario, np.linspace(0.0, horizon, elements + 1), np.tile([0.5, 0.1], (elements, 1))


def test_each_violation_is_named_with_its_size() -> None:
    scenario, t, controls = accelerating_turn()
    h = float(t[1] - t[0])
    states = rollout(np.zeros(5), controls, h, scenario.vehicle.wheelbase, "rk4", 64)
    clean = verify(scenario, t, states, controls)
    assert clean.dynamics_residual is not None and clean.dynamics_residual < 1e-9
    assert clean.heading_residual is not None and clean.heading_residual < 1e-9
    assert clean.drift is not None and clean.drift < 1e-9
    # v(t_f) = 2 m/s breaks both v_max and the terminal condition v_f = 0, phi too.
    assert set(clean.failures) == {"bounds", "boundary conditions"}
    assert clean.bound_violation is not None and math.isclose(clean.bound_violation, 1.0, abs_tol=1e-12)

    moved = states.copy()
    moved[4, 1] += 1e-3
    report = verify(scenario, t, moved, controls)
    assert "dynamics" in report.failures and "drift" not in report.failures
    assert math.isclose(report.dynamics_residual or 0.0, 1e-3, rel_tol=1e-6)
    assert math.isclose(report.drift or 0.0, 1e-3, rel_tol=1e-6)

    outside = Scenario(MapBounds(-1.0, 1.0, -1.0, 1.0), 4.0, State(0.0, 0.0), State(3.0, 0.0))
    report = verify(outside, t, states, controls)
    assert "map" in report.failures and report.map_violation is not None and report.map_violation > 1.0
    assert "map" not in verify(outside, t, states, controls, require_in_map=False).failures


def test_euler_nodes_are_not_the_motion_of_their_controls() -> None:
    """The paper's scheme holds the speed of each element's start over it: accelerating straight
    ahead at 0.5 m/s^2, the vehicle ends each element a h^2 / 2 = 6.25 cm beyond the next Euler
    node, and the motion from the start falls further behind the nodes at every element."""
    scenario, t, _ = accelerating_turn()
    controls = np.tile([0.5, 0.0], (len(t) - 1, 1))
    h = float(t[1] - t[0])
    euler = rollout(np.zeros(5), controls, h, scenario.vehicle.wheelbase, "euler", 1)
    report = verify(scenario, t, euler, controls)
    assert {"dynamics", "drift"} <= set(report.failures)
    assert report.dynamics_residual == pytest.approx(0.5 * h**2 / 2, rel=1e-9)
    assert report.drift == pytest.approx(0.5 * h**2 / 2 * (len(t) - 1), rel=1e-9)


def test_nan_is_a_failure_not_a_crash() -> None:
    scenario, t, states, controls = straight_drive()
    states[1, 0] = math.nan
    report = verify(scenario, t, states, controls)
    assert not report.passed and report.failures == ("not finite",)
    assert report.to_dict()["min_clearance"] is None


def test_an_obstacle_that_stops_between_samples_is_not_cut_short() -> None:
    """A Bézier that stops at ``duration`` jumps from 10 m/s to rest between two samples; its
    chord between them runs 5 cm behind it. The vehicle, driving away at 1 m/s, is 5 mm inside
    the obstacle at the instant it stops and clear at every sample of a 0.02 s grid."""
    vehicle = Vehicle()
    reach = vehicle.radius + 0.5
    gx = 20.0 + reach - 0.005 - 2.01  # G at t = 2.01 s
    start = State(gx - vehicle.centre_offset, 0.0, v=1.0)
    scenario = Scenario(
        MapBounds(-5.0, 40.0, -5.0, 5.0),
        4.0,
        start,
        State(30.0, 0.0, v=1.0),
        (Obstacle(0.5, Bezier([[0.0, 0.0], [20.0, 0.0]], duration=2.01)),),
    )
    t = np.linspace(0.0, 4.0, 9)
    states = np.column_stack([start.x + t, np.zeros_like(t), np.zeros_like(t), np.ones_like(t), np.zeros_like(t)])
    controls = np.zeros((8, 2))
    truth = motion_clearance(scenario, t, states[0], controls, step=1e-4)
    assert truth == pytest.approx(-0.005, abs=1e-4)
    for tolerances in (Tolerances(), Tolerances(max_samples=1)):
        report = verify(scenario, t, states, controls, tolerances=tolerances)
        assert report.certified_clearance is not None and report.certified_clearance <= truth + 1e-9
        assert "collision" in report.failures


coordinates = st.floats(-8.0, 8.0, allow_nan=False)


@st.composite
def obstacle(draw: st.DrawFn, horizon: float) -> Obstacle:
    """Obstacles the verifier must not be fooled by: Béziers that stop before the horizon,
    waypoints that turn sharply, and obstacles far faster than the vehicle."""
    radius = draw(st.floats(0.1, 1.5))
    kind = draw(st.sampled_from(["bezier", "waypoints", "fast"]))
    if kind == "bezier":
        points = draw(st.lists(st.tuples(coordinates, coordinates), min_size=2, max_size=5))
        return Obstacle(radius, Bezier(np.array(points), draw(st.floats(0.2, 1.5)) * horizon))
    if kind == "waypoints":
        count = draw(st.integers(2, 6))
        times = np.sort(draw(st.lists(st.floats(0.0, horizon), min_size=count, max_size=count, unique=True)))
        places = np.array(draw(st.lists(st.tuples(coordinates, coordinates), min_size=count, max_size=count)))
        if (np.diff(times) < 1e-3).any():
            times = np.linspace(0.0, horizon, count)
        return Obstacle(radius, Waypoints(times, places[:, 0], places[:, 1]))
    velocity = draw(st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0)))
    return Obstacle(radius, ConstantVelocity(draw(st.tuples(coordinates, coordinates)), velocity))


def bounded_controls(
    vehicle: Vehicle, h: float, raw: Iterable[tuple[float, float]], v: float = 0.0, phi: float = 0.0
) -> tuple[FloatArray, float, float]:
    """Controls from ``raw`` values in [-1, 1] scaled to the vehicle's bounds and clipped so that,
    from ``v`` and ``phi``, both stay within theirs at every node of elements ``h`` long; with the
    last node's v and phi."""
    controls = []
    for a, omega in raw:
        a = float(np.clip(a * vehicle.a_max, (-vehicle.v_max - v) / h, (vehicle.v_max - v) / h))
        omega = float(np.clip(omega * vehicle.omega_max, (-vehicle.phi_max - phi) / h, (vehicle.phi_max - phi) / h))
        controls.append((a, omega))
        v, phi = v + h * a, phi + h * omega
    return np.array(controls), v, phi


@st.composite
def motion_case(draw: st.DrawFn) -> tuple[Scenario, FloatArray, FloatArray, FloatArray]:
    """A scenario and the nodes and controls of a motion within the vehicle's bounds."""
    horizon = draw(st.floats(1.0, 4.0))
    elements = draw(st.integers(2, 8))
    vehicle = Vehicle(discs=draw(st.integers(1, 3)))
    h = horizon / elements
    v0 = draw(st.floats(-1.0, 1.0))
    phi0 = draw(st.floats(-0.35, 0.35))
    start = State(draw(coordinates), draw(coordinates), draw(st.floats(-3.2, 3.2)), v0, phi0)
    raw = draw(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=elements, max_size=elements))
    control_array, v, phi = bounded_controls(vehicle, h, raw, v0, phi0)
    start = State(start.x, start.y, start.theta, v0, phi0, control_array[0, 0], control_array[0, 1])
    obstacles = tuple(draw(st.lists(obstacle(horizon), min_size=1, max_size=3)))
    # The last sums may round past the bounds by an ulp, which the goal state would refuse.
    goal = State(0.0, 0.0, v=float(np.clip(v, -vehicle.v_max, vehicle.v_max)), phi=float(np.clip(phi, -vehicle.phi_max, vehicle.phi_max)))
    scenario = Scenario(MapBounds(-30.0, 30.0, -30.0, 30.0), horizon, start, goal, obstacles, vehicle)
    t = np.linspace(0.0, horizon, elements + 1)
    # 256 RK4 substeps: on 2 s elements that reverse at full steering 64 miss the motion by 1e-9 m,
    # which the test's own 1e-9 check of the nodes would then count against the verifier.
    states = rollout(np.array([start.x, start.y, start.theta, v0, phi0]), control_array, h, vehicle.wheelbase, "rk4", 256)
    return scenario, t, states, control_array


@pytest.mark.slow
@given(case=motion_case())
def test_certified_clearance_never_exceeds_the_true_minimum(case: tuple[Scenario, FloatArray, FloatArray, FloatArray]) -> None:
    scenario, t, states, controls = case
    truth = motion_clearance(scenario, t, states[0], controls, step=1e-3)
    report = verify(scenario, t, states, controls)
    assert report.certified_clearance is not None and report.min_clearance is not None
    assert report.dynamics_residual is not None and report.dynamics_residual < 1e-9 and report.drift is not None and report.drift < 1e-9
    # The brute force can only overstate the true minimum (by up to the closing speed times half
    # its step), the certified figure never may; and it is no looser than both paths' chord errors
    # twice over (the truth lies within them of the chord, the bound as far below it), at the
    # vehicle's and the obstacles' acceleration bounds.
    assert report.certified_clearance <= truth + 1e-9
    vehicle = scenario.vehicle
    ego = disc_acceleration(
        vehicle.v_max, math.tan(vehicle.phi_max), vehicle.a_max, vehicle.omega_max, vehicle.footprint()[0], vehicle.wheelbase
    ).max()
    obstacles = max(o.trajectory.acceleration_bound() for o in scenario.obstacles)
    closing = 2 * vehicle.v_max + max(o.trajectory.speed_bound() for o in scenario.obstacles)
    # The figure is certified at the first spacing, or at the finer one where the first falls short.
    tolerances = Tolerances()
    single = verify(scenario, t, states, controls, tolerances=replace(tolerances, sample_step=tolerances.first_step))
    step = tolerances.sample_step if {"map", "collision", "static collision"} & set(single.failures) else tolerances.first_step
    assert report.certified_clearance >= truth - 2 * (ego + obstacles) * step**2 / 8 - closing * 1e-3 / 2 - 1e-9
    assert report.certified_clearance <= report.min_clearance + 1e-12
    assert ("collision" in report.failures) == (report.certified_clearance < 0.0)
    # Fewer samples than nodes and breakpoints (as on long horizons) loosen the figure, never break it.
    coarse = verify(scenario, t, states, controls, tolerances=Tolerances(max_samples=3))
    assert coarse.samples < report.samples
    assert coarse.certified_clearance is not None and coarse.certified_clearance <= truth + 1e-9


@pytest.mark.slow
@given(case=motion_case())
def test_the_map_check_bounds_the_motion_between_samples(case: tuple[Scenario, FloatArray, FloatArray, FloatArray]) -> None:
    scenario, t, states, controls = case
    vehicle = scenario.vehicle
    times, dense = exact_motion(t, states[0], controls, vehicle.wheelbase, 1e-3)
    gx, gy = dense[:, 0] + vehicle.centre_offset * np.cos(dense[:, 2]), dense[:, 1] + vehicle.centre_offset * np.sin(dense[:, 2])
    # A map that holds every node's G, two of whose edges the motion may cross between nodes.
    nodes = np.isin(times, t)
    bounds = MapBounds(gx[nodes].min() - 1.0, gx[nodes].max() + 0.01, gy[nodes].min() - 0.01, gy[nodes].max() + 1.0)
    boxed = Scenario(bounds, scenario.horizon, scenario.start, scenario.goal, (), vehicle)
    outside = float(np.maximum.reduce([bounds.x_min - gx, gx - bounds.x_max, bounds.y_min - gy, gy - bounds.y_max]).max())
    report = verify(boxed, t, states, controls, require_in_map=True)
    assert report.map_violation is not None and report.map_violation >= max(0.0, outside) - 1e-9
    assert report.map_violation <= max(0.0, outside) + 0.05


@pytest.mark.slow
@given(case=motion_case(), step=st.floats(0.005, 2.0))
def test_the_motion_is_the_kinematic_bicycle(case: tuple[Scenario, FloatArray, FloatArray, FloatArray], step: float) -> None:
    """fsto.motion against textbook RK4 in steps of 0.1 ms: the same states at every sample."""
    scenario, t, states, controls = case
    times = sample_times(t, step)
    motion = replay(t, states[0], controls, scenario.vehicle.wheelbase, times)
    fine_times, fine = exact_motion(t, states[0], controls, scenario.vehicle.wheelbase, 1e-3)
    at = np.searchsorted(fine_times, times - 1e-12)
    close = np.abs(fine_times[at] - times) < 1e-9
    assert close[np.searchsorted(times, t)].all()
    assert np.abs(motion[close] - fine[at[close]]).max() < 1e-9


@given(steps=st.lists(st.floats(0.01, 3.0), min_size=1, max_size=12), sample_step=st.floats(0.005, 4.0))
def test_sample_times_cover_every_element_finely_and_keep_the_nodes(steps: list[float], sample_step: float) -> None:
    t = np.concatenate([[0.0], np.cumsum(steps)])
    extra = np.array([t[-1] / 3, t[-1] * 2, -1.0])
    times = sample_times(t, sample_step, extra)
    assert np.all(np.diff(times) > 0) and np.diff(times).max() <= sample_step * (1 + 1e-9)
    assert np.isin(t, times).all() and times[0] == t[0] and times[-1] == t[-1]
    assert t[-1] / 3 in times and t[-1] * 2 not in times and -1.0 not in times


@settings(max_examples=60, deadline=None)
@given(
    n_obstacles=st.integers(1, 40),
    seed=st.integers(0, 2**32 - 1),
    discs=st.integers(1, 3),
    motion_scale=st.sampled_from([0.3, 1.0, 3.0]),
    breakpoints_sampled=st.booleans(),
)
def test_the_screened_clearance_is_that_of_every_sample(
    n_obstacles: int, seed: int, discs: int, motion_scale: float, breakpoints_sampled: bool
) -> None:
    # Table II's obstacles about a random drive of the vehicle: most blocks far, some touching.
    scenario = table2_case(n_obstacles, seed % 10_000, Vehicle(discs=discs), motion_scale)
    rng = np.random.default_rng(seed)
    vehicle, elements = scenario.vehicle, 80
    h = scenario.horizon / elements
    control_array, _, _ = bounded_controls(vehicle, h, rng.uniform(-1.0, 1.0, size=(elements, 2)))
    t = np.linspace(0.0, scenario.horizon, elements + 1)
    breakpoints = np.concatenate([o.trajectory.breakpoints() for o in scenario.obstacles])
    times = sample_times(t, Tolerances().sample_step, breakpoints if breakpoints_sampled else None)
    motion = replay(t, np.array([0.0, 5.0, 0.0, 0.0, 0.0]), control_array, vehicle.wheelbase, times)
    element = np.clip(np.searchsorted(t, times[:-1], side="right") - 1, 0, elements - 1)
    bows = disc_bows(scenario, motion, control_array[element], np.diff(times))
    positions = scenario.obstacle_positions(times)
    screened = footprint_clearance(scenario, times, motion, bows, positions, breakpoints_sampled)
    assert screened == every_sample_clearance(scenario, times, motion, bows, positions, breakpoints_sampled)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), discs=st.integers(1, 3), boxes=st.integers(1, 30))
def test_the_screened_static_clearance_is_that_of_every_sample_and_a_lower_bound(seed: int, discs: int, boxes: int) -> None:
    # Random boxes and triangles about a random drive: most far, some touched or crossed.
    rng = np.random.default_rng(seed)
    corners = rng.uniform((0.0, -2.0), (40.0, 12.0), size=(boxes, 2))
    sizes = rng.uniform(0.2, 4.0, size=(boxes, 2))
    pieces = [Polygon.box(x, y, x + w, y + h) for (x, y), (w, h) in zip(corners, sizes)]
    pieces.append(Polygon([[10.0, 2.0], [12.0, 2.5], [11.0, 4.0]]))
    scenario = replace(table2_case(0, 0, Vehicle(discs=discs)), static=StaticGeometry(tuple(pieces)))
    vehicle, elements = scenario.vehicle, 40
    h = scenario.horizon / elements
    control_array, _, _ = bounded_controls(vehicle, h, rng.uniform(-1.0, 1.0, size=(elements, 2)))
    t = np.linspace(0.0, scenario.horizon, elements + 1)
    start = np.array([0.0, 5.0, 0.0, 0.0, 0.0])
    times = sample_times(t, Tolerances().sample_step, None)
    motion = replay(t, start, control_array, vehicle.wheelbase, times)
    element = np.clip(np.searchsorted(t, times[:-1], side="right") - 1, 0, elements - 1)
    bows = disc_bows(scenario, motion, control_array[element], np.diff(times))
    certified, _ = static_clearance(scenario, motion, bows)
    assert certified == every_sample_static_clearance(scenario, motion, bows)
    # A lower bound: never above the clearance of the exact motion sampled finely.
    assert certified <= motion_static_clearance(scenario, t, start, control_array, 0.005) + 1e-9


def test_a_drive_through_a_wall_is_a_static_collision() -> None:
    scenario = replace(table2_case(0, 0), static=StaticGeometry((Polygon.box(19.0, 0.0, 21.0, 10.0),)))
    t = np.linspace(0.0, 40.0, 81)
    controls = np.zeros((80, 2))
    controls[:2, 0] = 1.0  # to 1 m/s, then straight on through the wall
    motion = replay(t, np.array([0.0, 5.0, 0.0, 0.0, 0.0]), controls, scenario.vehicle.wheelbase, t)
    report = verify(replace(scenario, goal=State(40.0, 5.0, v=1.0)), t, motion, controls)
    assert "static collision" in report.failures and report.static_clearance is not None and report.static_clearance < -2.0
    assert report.static_clearance_piece == 0
