"""A success is a motion the vehicle can drive: the controls, replayed, give the states."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fsto
import reference_motion
from brute_force import exact_motion
from fsto import OcpSettings, Planner, PlannerSettings, Vehicle
from fsto.discretization import element_map, rollout, substeps_for
from fsto.motion import element_ends, replay, sample_times
from fsto.scenarios import paper_example, table2_case

PLANS = {seed: fsto.plan(table2_case(10, seed)) for seed in (3, 11)}


def replay_from_json(document: str, substeps: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """What another program does with a result file: read the controls and the motion's
    convention, hold the controls over each element, integrate the kinematic bicycle with RK4."""
    data = json.loads(document)["trajectory"]
    motion = data["motion"]
    assert motion["model"] == "kinematic_bicycle" and motion["controls"] == "held"
    t, wheelbase = np.array(data["t"]), motion["wheelbase"]
    state = np.array([data[name][0] for name in ("x", "y", "theta", "v", "phi")])
    nodes = [state]
    for k in range(len(t) - 1):
        a, omega = data["a"][k], data["omega"][k]
        d = (t[k + 1] - t[k]) / substeps
        for _ in range(substeps):

            def rate(z: np.ndarray, a: float = a, omega: float = omega) -> np.ndarray:
                return np.array([z[3] * np.cos(z[2]), z[3] * np.sin(z[2]), z[3] * np.tan(z[4]) / wheelbase, a, omega])

            k1 = rate(state)
            k2 = rate(state + d / 2 * k1)
            k3 = rate(state + d / 2 * k2)
            k4 = rate(state + d * k3)
            state = state + d / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        nodes.append(state)
    states = np.column_stack([data[name] for name in ("x", "y", "theta", "v", "phi")])
    return np.array(nodes), states


@pytest.mark.parametrize("seed", sorted(PLANS))
def test_a_result_file_alone_replays_to_its_states(seed: int) -> None:
    result = PLANS[seed]
    assert result.success
    replayed, states = replay_from_json(result.to_json())
    # Open loop from the start the motion stays within a millimetre of every node (the verifier
    # allows a centimetre), and from each node each element ends at the next within 1e-4 m.
    assert np.hypot(*(replayed[:, :2] - states[:, :2]).T).max() < 1e-3
    assert np.abs(replayed[:, 3:] - states[:, 3:]).max() < 1e-6
    data = json.loads(result.to_json())["trajectory"]
    h = float(data["t"][1] - data["t"][0])
    wheelbase = data["motion"]["wheelbase"]
    ends = np.array([element_map(states[k], (data["a"][k], data["omega"][k]), h, wheelbase, "rk4", 64) for k in range(len(states) - 1)])
    assert np.hypot(*(ends[:, :2] - states[1:, :2]).T).max() < 1e-4
    assert np.abs(ends[:, 2] - states[1:, 2]).max() < 1e-5


def test_the_solver_integrates_the_scheme_the_reference_integrates() -> None:
    """The Rust solver's nodes follow the numpy reference of its RK4 from node to node, to the
    solver's acceptable level (1e-5); the reference is in turn the exact motion to the
    integration tolerance."""
    for seed, result in PLANS.items():
        trajectory = result.trajectory
        assert trajectory is not None and trajectory.scheme == "rk4" and trajectory.substeps == 1, seed
        states, controls = trajectory.states, trajectory.controls
        h = float(trajectory.t[1] - trajectory.t[0])
        stepped = np.array(element_map(states[:-1].T, controls.T, h, trajectory.wheelbase, "rk4", trajectory.substeps)).T
        assert np.abs(stepped - states[1:]).max() < 2e-5, seed


@pytest.mark.slow
def test_rk4_substeps_meet_the_integration_tolerance() -> None:
    vehicle = Vehicle()
    assert substeps_for(vehicle, 0.5, 6e-5) == 1 and substeps_for(vehicle, 0.5, 1e-5) == 2 and substeps_for(vehicle, 0.25, 1e-5) == 1
    assert substeps_for(vehicle, 0.5, 1e-7) > 2
    # Long elements need more; the tolerance holds at the vehicle's extremes.
    rng = np.random.default_rng(0)
    for h in (0.5, 2.0):
        substeps = substeps_for(vehicle, h, 1e-5)
        for _ in range(20):
            v0, phi0 = rng.uniform(-1, 1), rng.uniform(-0.35, 0.35)
            a = float(np.clip(rng.uniform(-1, 1), (-1 - v0) / h, (1 - v0) / h))
            omega = float(np.clip(rng.uniform(-0.3, 0.3), (-0.35 - phi0) / h, (0.35 - phi0) / h))
            start = np.array([0.0, 0.0, rng.uniform(-3, 3), v0, phi0])
            coarse = rollout(start, np.array([[a, omega]]), h, vehicle.wheelbase, "rk4", substeps)[-1]
            _, exact = exact_motion(np.array([0.0, h]), start, np.array([[a, omega]]), vehicle.wheelbase, 1e-4)
            assert math.hypot(*(coarse[:2] - exact[-1, :2])) < 1e-5 and abs(coarse[2] - exact[-1, 2]) < 1e-6


def test_an_element_rk4_cannot_integrate_is_an_input_error() -> None:
    scenario = paper_example()
    with pytest.raises(fsto.InvalidInputError, match=r"OcpSettings\.elements"):
        Planner(PlannerSettings(ocp=OcpSettings(elements=2, integration_tolerance=1e-12))).plan(scenario)


@functools.cache
def fine_motion() -> tuple[np.ndarray, np.ndarray]:
    trajectory = PLANS[3].trajectory
    assert trajectory is not None and trajectory.wheelbase is not None
    return exact_motion(trajectory.t, trajectory.states[0], trajectory.controls, trajectory.wheelbase, 1e-3)


@given(st.lists(st.floats(0.0, 40.0), min_size=1, max_size=30))
def test_sample_gives_the_motion_at_any_time(times: list[float]) -> None:
    trajectory = PLANS[3].trajectory
    assert trajectory is not None
    sampled = trajectory.sample(times)
    fine_t, fine = fine_motion()
    # Interpolated between the brute force's 1 ms samples, which the motion bends over by far less.
    reference = np.column_stack([np.interp(times, fine_t, fine[:, i]) for i in range(5)])
    assert sampled.shape == (len(times), 5)
    assert np.abs(sampled - reference).max() < 1e-5
    at_nodes = trajectory.sample(trajectory.t)
    assert np.hypot(*(at_nodes[:, :2] - trajectory.states[:, :2]).T).max() < 1e-3
    with pytest.raises(fsto.InvalidInputError, match="within"):
        trajectory.sample([41.0])


@st.composite
def held_controls(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Node times of uneven elements, a start, controls that keep the paper's vehicle within its
    bounds, and shares of the horizon to sample at besides."""
    steps = np.array(draw(st.lists(st.floats(0.05, 3.0), min_size=1, max_size=10)))
    t = np.concatenate([[0.0], np.cumsum(steps)])
    start = np.array([draw(st.floats(-20, 20)), draw(st.floats(-20, 20)), draw(st.floats(-3.2, 3.2)), draw(st.floats(-1, 1)), 0.0])
    start[4] = draw(st.floats(-0.35, 0.35))
    v, phi, controls = start[3], start[4], []
    for h in steps:
        a = float(np.clip(draw(st.floats(-1.0, 1.0)), (-1 - v) / h, (1 - v) / h))
        omega = float(np.clip(draw(st.floats(-0.3, 0.3)), (-0.35 - phi) / h, (0.35 - phi) / h))
        controls.append((a, omega))
        v, phi = v + a * h, phi + omega * h
    return t, start, np.array(controls), np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=12)))


@given(case=held_controls(), step=st.floats(0.005, 2.0))
def test_the_core_motion_is_its_numpy_reference(case: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], step: float) -> None:
    """rust/src/motion.rs against tests/reference_motion.py: the same sample times, and the same
    motion and element ends to rounding."""
    t, start, controls, shares = case
    wheelbase = Vehicle().wheelbase
    extra = t[0] + shares * (t[-1] - t[0])
    times = sample_times(t, step, extra)
    np.testing.assert_allclose(times, reference_motion.sample_times(t, step, extra), rtol=0, atol=1e-12)
    motion = replay(t, start, controls, wheelbase, times)
    np.testing.assert_allclose(motion, reference_motion.replay(t, start, controls, wheelbase, times), rtol=0, atol=1e-9)
    # Every node's state from the replay; each element from its own node ends where the next begins.
    nodes = motion[np.searchsorted(times, t)]
    ends = element_ends(t, nodes, controls, wheelbase)
    np.testing.assert_allclose(ends, reference_motion.element_ends(t, nodes, controls, wheelbase), rtol=0, atol=1e-9)
    assert np.abs(ends - nodes[1:]).max() < 1e-8


def test_motion_input_the_core_cannot_integrate_is_an_input_error() -> None:
    t, start, controls = np.array([0.0, 1.0, 2.0]), np.zeros(5), np.zeros((2, 2))
    wheelbase = Vehicle().wheelbase
    for bad, match in [
        ((t, start, controls[:1], wheelbase, t), "controls"),
        ((t, start[:4], controls, wheelbase, t), "start"),
        ((t, start, controls, 0.0, t), "wheelbase"),
        ((t, start, controls, wheelbase, np.array([0.0, 2.0])), "times"),
        ((t, start, np.full((2, 2), np.nan), wheelbase, t), "controls"),
        ((np.array([0.0, 1.0, 1.0]), start, controls, wheelbase, t), "t"),
    ]:
        with pytest.raises(fsto.InvalidInputError, match=match):
            replay(*bad)
    with pytest.raises(fsto.InvalidInputError, match="states"):
        element_ends(t, np.zeros((2, 5)), controls, wheelbase)
    with pytest.raises(fsto.InvalidInputError, match="step"):
        sample_times(t, 0.0)
