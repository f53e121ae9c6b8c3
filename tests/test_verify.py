"""The independent verifier: it must catch every violation and never overstate clearance."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fsto import Bezier, ConstantVelocity, MapBounds, Obstacle, Scenario, State, Vehicle, verify
from fsto.verify import Tolerances, dense_states
from fsto.model import FloatArray


def centre_clearance(scenario: Scenario, times: FloatArray, gx: FloatArray, gy: FloatArray, radius: float | None = None) -> float:
    """Least clearance between a disc (the covering circle unless ``radius`` says otherwise)
    centred at (gx, gy) and every obstacle on its true path, at ``times``."""
    positions = scenario.obstacle_positions(times)
    radius = scenario.vehicle.radius if radius is None else radius
    return min(
        float((np.hypot(gx - p[:, 0], gy - p[:, 1]) - radius - o.radius).min())
        for o, p in zip(scenario.obstacles, positions)
    )


def dense_clearance(scenario: Scenario, t: FloatArray, states: FloatArray, step: float) -> float:
    """Brute force: the ego's P and heading linear between nodes, every obstacle on its true path,
    every disc of the footprint."""
    times = np.arange(0.0, t[-1], step)
    times = np.append(times, t[-1])
    x, y, theta = (np.interp(times, t, states[:, i]) for i in range(3))
    offsets, radius = scenario.vehicle.footprint()
    return min(centre_clearance(scenario, times, x + d * np.cos(theta), y + d * np.sin(theta), radius) for d in offsets)


def euler_rollout(vehicle: Vehicle, start: State, h: float, controls: FloatArray) -> FloatArray:
    states = [np.array([start.x, start.y, start.theta, start.v, start.phi])]
    for a, omega in controls:
        x, y, theta, v, phi = states[-1]
        states.append(np.array([
            x + h * v * math.cos(theta), y + h * v * math.sin(theta),
            theta + h * v * math.tan(phi) / vehicle.wheelbase, v + h * a, phi + h * omega,
        ]))
    return np.array(states)


def straight_drive() -> tuple[Scenario, FloatArray, FloatArray, FloatArray]:
    """One 10 s element at 1 m/s along y = 0, with a static obstacle at x = 5 beside the path."""
    scenario = Scenario(
        MapBounds(-5.0, 20.0, -5.0, 5.0), 10.0, State(0.0, 0.0, v=1.0), State(10.0, 0.0, v=1.0),
        (Obstacle(0.5, ConstantVelocity((5.707, 0.0))),),
    )
    t = np.array([0.0, 10.0])
    states = np.array([[0.0, 0.0, 0.0, 1.0, 0.0], [10.0, 0.0, 0.0, 1.0, 0.0]])
    return scenario, t, states, np.zeros((1, 2))


def test_collision_between_nodes_is_caught() -> None:
    scenario, t, states, controls = straight_drive()
    report = verify(scenario, t, states, controls)
    # Both nodes are more than R + r = 2.5 m away, the middle of the element runs through it.
    assert report.dynamics_residual == 0.0 and report.bound_violation == 0.0
    assert report.failures == ("collision",)
    assert report.min_clearance is not None and report.min_clearance_time is not None
    assert math.isclose(report.min_clearance, -2.5, abs_tol=1e-9)
    assert math.isclose(report.min_clearance_time, 5.0, abs_tol=0.02)
    assert report.certified_clearance is not None and report.certified_clearance <= report.min_clearance
    # The paper's node-only test sees nothing wrong: the nearer node is 5.707 - 0.707 - 2.5 away.
    assert report.node_clearance is not None and math.isclose(report.node_clearance, 2.5, abs_tol=1e-9)


def test_each_violation_is_named_with_its_size() -> None:
    vehicle = Vehicle()
    scenario = Scenario(MapBounds(-50.0, 50.0, -50.0, 50.0), 4.0, State(0.0, 0.0), State(3.0, 0.0))
    h = 0.5
    controls = np.tile([0.5, 0.1], (8, 1))
    states = euler_rollout(vehicle, scenario.start, h, controls)
    t = np.linspace(0.0, 4.0, 9)
    clean = verify(scenario, t, states, controls)
    assert clean.dynamics_residual is not None and clean.dynamics_residual < 1e-12
    # v(t_f) = 2 m/s breaks both v_max and the terminal condition v_f = 0, phi too.
    assert set(clean.failures) == {"bounds", "boundary conditions"}
    assert clean.bound_violation is not None and math.isclose(clean.bound_violation, 1.0, abs_tol=1e-12)

    moved = states.copy()
    moved[4, 1] += 1e-3
    assert "dynamics" in verify(scenario, t, moved, controls).failures
    assert math.isclose(verify(scenario, t, moved, controls).dynamics_residual or 0.0, 1e-3, rel_tol=1e-6)

    outside = Scenario(MapBounds(-1.0, 1.0, -1.0, 1.0), 4.0, State(0.0, 0.0), State(3.0, 0.0))
    report = verify(outside, t, states, controls)
    assert "map" in report.failures and report.map_violation is not None and report.map_violation > 1.0
    assert "map" not in verify(outside, t, states, controls, require_in_map=False).failures


def test_nan_is_a_failure_not_a_crash() -> None:
    scenario, t, states, controls = straight_drive()
    states[1, 0] = math.nan
    report = verify(scenario, t, states, controls)
    assert not report.passed and report.failures == ("not finite",)
    assert report.to_dict()["min_clearance"] is None


coordinates = st.floats(-10.0, 10.0, allow_nan=False)


@given(
    points=st.lists(st.tuples(coordinates, coordinates), min_size=2, max_size=5),
    radius=st.floats(0.1, 2.0),
    nodes=st.lists(st.tuples(coordinates, coordinates, st.floats(-4.0, 4.0)), min_size=3, max_size=6),
)
def test_certified_clearance_never_exceeds_the_true_minimum(
    points: list[tuple[float, float]], radius: float, nodes: list[tuple[float, float, float]]
) -> None:
    horizon = 4.0
    scenario = Scenario(
        MapBounds(-20.0, 20.0, -20.0, 20.0), horizon, State(nodes[0][0], nodes[0][1]), State(0.0, 0.0),
        (Obstacle(radius, Bezier(np.array(points), horizon)),),
    )
    t = np.linspace(0.0, horizon, len(nodes))
    states = np.zeros((len(nodes), 5))
    states[:, :3] = nodes
    report = verify(scenario, t, states, np.zeros((len(nodes) - 1, 2)))
    truth = dense_clearance(scenario, t, states, step=2e-4)
    assert report.certified_clearance is not None and report.min_clearance is not None
    # The brute force can only overstate the true minimum, the certified figure never may.
    assert report.certified_clearance <= truth + 1e-9
    assert report.certified_clearance <= report.min_clearance
    assert report.node_clearance is not None and report.min_clearance <= report.node_clearance + 1e-12
    assert ("collision" in report.failures) == (report.certified_clearance < 0.0)
    # Fewer samples than nodes and pieces (as on long horizons) loosen the figure, never break it.
    coarse = verify(scenario, t, states, np.zeros((len(nodes) - 1, 2)), tolerances=Tolerances(max_samples=3))
    assert coarse.samples <= len(nodes) + 3 < report.samples
    assert coarse.certified_clearance is not None and coarse.certified_clearance <= truth + 1e-9


@given(
    steps=st.lists(st.floats(0.01, 3.0), min_size=1, max_size=12),
    sample_step=st.floats(0.005, 4.0),
)
def test_dense_states_sample_every_element_finely_and_keep_the_nodes(steps: list[float], sample_step: float) -> None:
    t = np.concatenate([[0.0], np.cumsum(steps)])
    states = np.random.default_rng(len(steps)).normal(size=(len(t), 5))
    times, dense = dense_states(t, states, sample_step)
    assert np.all(np.diff(times) > 0) and np.diff(times).max() <= sample_step * (1 + 1e-12)
    # Every node is a sample, with its own state, and between nodes the states are linear in time.
    at = np.searchsorted(times, t)
    assert np.allclose(times[at], t, rtol=0, atol=1e-12) and np.allclose(dense[at], states, rtol=0, atol=1e-12)
    element = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    share = (times - t[element]) / (t[element + 1] - t[element])
    assert np.allclose(dense, states[element] + share[:, None] * (states[element + 1] - states[element]), atol=1e-9)
