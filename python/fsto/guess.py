"""Initial guesses for Stage 2: every NLP variable from a path of rear-axle positions over time.

The rough path of Stage 1 and the paper's competitor, the straight line from start to goal, both
pass through :func:`guess_from_path`, so that the two warm starts differ only in the path.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from fsto.model import FloatArray, Scenario
from fsto.ocp import Guess

# Below this displacement per element the vehicle counts as waiting and keeps its heading.
_STILL = 1e-9


def guess_from_path(
    scenario: Scenario,
    times: FloatArray,
    path_t: FloatArray,
    path_x: FloatArray,
    path_y: FloatArray,
    point: Literal["rear_axle", "centre"] = "rear_axle",
) -> Guess:
    """Resamples the path to the node ``times`` and derives heading, speed (negative where the
    vehicle backs along the path), steering and controls from its differences, each clipped to
    the vehicle's bounds and matched to the start state.

    A path of the centre G (``point="centre"``) is moved back to the rear axle along the heading
    of its own motion, since G moves the way the vehicle points."""
    vehicle, start, goal = scenario.vehicle, scenario.start, scenario.goal
    h = float(times[1] - times[0])
    x = np.interp(times, path_t, path_x)
    y = np.interp(times, path_t, path_y)
    dx, dy = np.diff(x), np.diff(y)
    length = np.hypot(dx, dy)

    # Heading of each move, driving forwards or backwards, whichever turns the vehicle less from
    # its heading before (the start's at first): a path that leaves behind the vehicle is
    # reversed along, not taken after a half turn on the spot, which the bicycle cannot make. A
    # waiting element keeps the last heading.
    moved = length > _STILL
    direction = np.arctan2(dy, dx)
    heading, gear = np.empty(len(length)), np.ones(len(length))
    previous = start.theta
    for k in range(len(length)):
        if moved[k]:
            turn = (direction[k] - previous + np.pi) % (2 * np.pi) - np.pi
            if abs(turn) > np.pi / 2:
                turn -= np.copysign(np.pi, turn)
                gear[k] = -1.0
            previous += turn
        heading[k] = previous
    theta = np.concatenate([[start.theta], heading])
    if point == "centre":
        x = x - vehicle.centre_offset * np.cos(theta)
        y = y - vehicle.centre_offset * np.sin(theta)
        x[0], y[0] = start.x, start.y
        dx, dy = np.diff(x), np.diff(y)
        length = np.hypot(dx, dy)
        length[~moved] = 0.0

    v = np.empty_like(times)
    v[:-1] = gear * np.minimum(length / h, vehicle.v_max)
    v[0], v[-1] = start.v, goal.v
    with np.errstate(divide="ignore", invalid="ignore"):
        # theta' = v tan(phi) / L: the turn per signed length travelled.
        curvature = np.where(length > _STILL, np.diff(theta) / (gear * np.maximum(length, _STILL)), 0.0)
    phi = np.empty_like(times)
    phi[:-1] = np.clip(np.arctan(vehicle.wheelbase * curvature), -vehicle.phi_max, vehicle.phi_max)
    phi[0], phi[-1] = start.phi, goal.phi

    a = np.clip(np.diff(v) / h, -vehicle.a_max, vehicle.a_max)
    omega = np.clip(np.diff(phi) / h, -vehicle.omega_max, vehicle.omega_max)
    a[0], omega[0] = start.a, start.omega
    return Guess(np.column_stack([x, y, theta, v, phi]), np.column_stack([a, omega]))


def straight_line_guess(scenario: Scenario, times: FloatArray) -> Guess:
    """The paper's competitor: start to goal at constant speed over the horizon."""
    start, goal = scenario.start, scenario.goal
    return guess_from_path(scenario, times, np.array([0.0, scenario.horizon]), np.array([start.x, goal.x]), np.array([start.y, goal.y]))
