"""Terminal safety: a plan must not end where collision is inevitable right after t_f."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fsto import MapBounds, Obstacle, OcpSettings, Planner, PlannerSettings, PlanStatus, Scenario, State, Vehicle, Waypoints, verify
from fsto.model import FloatArray
from fsto.verify import braking_states

# A 3 m obstacle sweeps across the goal at 5 m/s, 2 s after t_f: a vehicle at rest there cannot
# get out of its way.
SWEEP = Scenario(
    MapBounds(0, 40, 0, 10),
    20.0,
    State(0, 5),
    State(15, 5),
    (Obstacle(3.0, Waypoints([0, 20, 30], [15.7, 15.7, 15.7], [40, 15, -35])),),
)


def reach(vehicle: Vehicle, tau: float) -> float:
    """Farthest the centre G of a vehicle at rest can get in ``tau`` seconds, whatever it does:
    P's travel at a_max up to v_max, plus G's swing as the heading turns on the way."""
    accelerating = min(tau, vehicle.v_max / vehicle.a_max)
    travel = vehicle.a_max * accelerating**2 / 2 + vehicle.v_max * (tau - accelerating)
    return travel * (1 + vehicle.centre_offset * math.tan(vehicle.phi_max) / vehicle.wheelbase)


def collision_inevitable(scenario: Scenario, final: FloatArray, window: float) -> bool:
    """True when, at some instant of the window after t_f, an obstacle covers every place the
    covering circle of a vehicle at rest in ``final`` could have reached."""
    vehicle = scenario.vehicle
    assert abs(final[3]) < 1e-9
    gx, gy = final[0] + vehicle.centre_offset * math.cos(final[2]), final[1] + vehicle.centre_offset * math.sin(final[2])
    for tau in np.linspace(0.0, window, 501):
        for obstacle, (ox, oy) in zip(scenario.obstacles, scenario.obstacle_positions([scenario.horizon + tau])[:, 0]):
            if math.hypot(ox - gx, oy - gy) + reach(vehicle, tau) < vehicle.radius + obstacle.radius:
                return True
    return False


def test_a_plan_without_terminal_safety_ends_in_inevitable_collision_and_one_with_it_does_not() -> None:
    plain = Planner().plan(SWEEP)
    safe = Planner(PlannerSettings(ocp=OcpSettings(terminal_safety=5.0))).plan(SWEEP)
    assert plain.trajectory is not None and safe.trajectory is not None
    # Without terminal safety the plan reaches the goal and is fine up to t_f...
    assert plain.status is PlanStatus.SUCCESS
    np.testing.assert_allclose(plain.trajectory.states[-1, :2], [15.0, 5.0], atol=1e-3)
    assert collision_inevitable(SWEEP, plain.trajectory.states[-1], 5.0)
    late = verify(SWEEP, plain.trajectory.t, plain.trajectory.states, plain.trajectory.controls, terminal_safety=5.0)
    assert late.failures == ("terminal safety",)
    # ...fsto's ends out of the obstacle's way, further from the goal.
    assert safe.status is PlanStatus.SUCCESS, safe.summary()
    assert not collision_inevitable(SWEEP, safe.trajectory.states[-1], 5.0)
    assert safe.verification is not None and safe.verification.passed
    assert safe.stage2.cost is not None and plain.stage2.cost is not None and safe.stage2.cost > plain.stage2.cost + 10.0


@given(st.floats(-1, 1), st.floats(-0.35, 0.35), st.floats(-math.pi, math.pi))
@example(1.0, 2.349336122083205e-11, 1.0)  # a curvature so small that arc formulas cancel
def test_braking_stops_within_the_stopping_distance_on_the_steering_arc(v: float, phi: float, theta: float) -> None:
    scenario = Scenario(MapBounds(-10, 10, -10, 10), 1.0, State(0, 0), State(0, 0))
    vehicle = scenario.vehicle
    after, states, controls = braking_states(scenario, np.array([1.0, 2.0, theta, v, phi]), 3.0, 0.01)
    assert (np.abs(controls[:, 0]) <= vehicle.a_max).all() and (controls[:, 1] == 0.0).all()
    assert after[0] == 0.0 and after[-1] == pytest.approx(3.0) and np.diff(after).max() <= 0.01 + 1e-12
    assert states[-1, 3] == 0.0 and np.all(np.abs(np.diff(states[:, 3])) <= vehicle.a_max * 0.01 + 1e-12)
    travelled = np.hypot(np.diff(states[:, 0]), np.diff(states[:, 1])).sum()
    assert travelled == pytest.approx(v**2 / (2 * vehicle.a_max), abs=1e-6)
    # The heading turns by the arc length times the curvature, in the direction of travel.
    assert states[-1, 2] - theta == pytest.approx(math.copysign(travelled, v) * math.tan(phi) / vehicle.wheelbase, abs=1e-6)
