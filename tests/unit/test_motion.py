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
from brute_force import exact_motion
from fsto import OcpSettings, Planner, PlannerSettings, Vehicle
from fsto.discretization import element_map, rollout, substeps_for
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
