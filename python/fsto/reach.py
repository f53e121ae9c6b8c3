"""Proofs, before any solver runs, that a Stage 2 problem has no solution.

From its start the vehicle can only get so far by each node: P travels at most
``s_k = h sum_{m<k} min(v_max, |v_0| + m h a_max)`` under the Euler dynamics of the OCP, the heading
turns by at most ``s_k tan(phi_max) / L``, and a point d ahead of P moves by at most
``s_k + |d| min(2, s_k tan(phi_max) / L)``. A row that asks a footprint disc to keep farther from
an obstacle than the farthest place it can reach, a map row the body's centre cannot reach, or an
end speed or steering angle the bounded controls cannot reach, makes the problem infeasible whatever
the solver and its start. Only hard rows prove anything: the elastic slack of fsto's default
formulation lets the collision rows of the intermediate nodes always be met (and a plan whose slack
stays within the rows' safety margins still verifies), so with it only the last node's rows count,
with the terminal and map rows. Such a problem is reported as ``infeasible`` at once instead of being
handed to a solver that would spend its budget, or, in fatrop's restoration phase, never return.
"""

from __future__ import annotations

import math

import numpy as np

from fsto.model import FloatArray, Scenario

# A row counts as out of reach only when it misses by more than this (relative and in metres), so
# that a conflict is a proof, not a rounding artefact.
TOLERANCE = 1e-9


def travel(scenario: Scenario, times: FloatArray) -> FloatArray:
    """The most P can travel from the start by each node of ``times`` (equally spaced from 0)."""
    vehicle = scenario.vehicle
    h = float(times[1] - times[0])
    speeds = np.minimum(vehicle.v_max, abs(scenario.start.v) + h * vehicle.a_max * np.arange(len(times) - 1))
    return np.concatenate([[0.0], np.cumsum(h * speeds)])


def point_reach(scenario: Scenario, distance_travelled: FloatArray, offsets: FloatArray) -> FloatArray:
    """The most each point ``offsets`` ahead of P can move when P travels ``distance_travelled``:
    shape (points, samples)."""
    vehicle = scenario.vehicle
    turn = np.minimum(2.0, distance_travelled * math.tan(vehicle.phi_max) / vehicle.wheelbase)
    reach: FloatArray = distance_travelled[None, :] + np.abs(offsets)[:, None] * turn[None, :]
    return reach


def first_conflict(
    scenario: Scenario,
    times: FloatArray,
    positions: FloatArray,
    distances: FloatArray,
    terminal: tuple[FloatArray, FloatArray] | None,
    terminal_safety: float,
    map_inset: float | None,
    elastic: bool,
) -> str | None:
    """Why the OCP on the nodes ``times`` has no solution, or None when this proves nothing.

    ``positions`` (obstacles, nodes, 2) and ``distances`` (discs, obstacles, nodes) are the node
    collision rows, imposed from node 1 on; ``terminal`` the rows at t_f for the obstacles over
    ``[t_f, t_f + terminal_safety]``, as :func:`fsto.ocp.terminal_requirements` gives them;
    ``map_inset`` how far inside the map the body's centre must stay at each node from node 1 on
    (None: no map rows). With ``elastic`` the collision rows of nodes 1 to NE - 1 carry a slack
    and can always be met, so only the last node's rows count."""
    vehicle, start, goal = scenario.vehicle, scenario.start, scenario.goal
    h = float(times[1] - times[0])
    # a_0 and omega_0 are the start's; the later elements' controls are free within their bounds.
    for name, rate, bound in (("v", start.a, vehicle.a_max), ("phi", start.omega, vehicle.omega_max)):
        needed = getattr(goal, name) - getattr(start, name) - h * rate
        if abs(needed) > (len(times) - 2) * h * bound * (1 + TOLERANCE) + TOLERANCE:
            return (
                f"the goal's {name} = {getattr(goal, name):g} cannot be reached from the start's {getattr(start, name):g} "
                f"within the horizon of {scenario.horizon:g} s at the vehicle's bound {bound:g} on its rate"
            )
    s = travel(scenario, times)
    offsets, _ = vehicle.footprint()
    reach = point_reach(scenario, s, offsets)
    angle = np.array([math.cos(start.theta), math.sin(start.theta)])
    origins = np.array([start.x, start.y])[None, :] + offsets[:, None] * angle[None, :]
    # (where the disc is, obstacle instants, obstacle places, distances, reach, first row imposed)
    checks = [("", times, positions, distances, reach, len(times) - 1 if elastic else 1)]
    if terminal is not None:
        samples = terminal[0].shape[1]
        instants = scenario.horizon + np.linspace(0.0, terminal_safety, samples)
        checks.append((f" at t_f = {scenario.horizon:g} s", instants, terminal[0], terminal[1], np.repeat(reach[:, -1:], samples, axis=1), 0))
    for when, instants, places, required, reachable, first in checks:
        if places.size == 0:
            continue
        # (discs, obstacles, samples from the first imposed): the farthest a disc centre can get from the obstacle.
        gaps = places[None, :, first:, :] - origins[:, None, None, :]
        farthest = np.sqrt(gaps[..., 0] ** 2 + gaps[..., 1] ** 2) + reachable[:, None, first:]
        imposed = required[:, :, first:]
        missing = imposed - farthest > TOLERANCE * (1.0 + imposed)
        if missing.any():
            disc, obstacle, sample = (int(i) for i in np.argwhere(missing)[0])
            return (
                f"footprint disc {disc}{when} must keep {imposed[disc, obstacle, sample]:.6g} m from where obstacle {obstacle} is "
                f"at t = {instants[first + sample]:g} s, but no motion from the start gets it farther than {farthest[disc, obstacle, sample]:.6g} m"
            )
    bounds = scenario.map
    # A map too small for the inset is an input error, which the OCP raises with its fix.
    if map_inset is not None and 2 * map_inset <= min(bounds.x_max - bounds.x_min, bounds.y_max - bounds.y_min):
        centre = np.array([start.x, start.y]) + vehicle.centre_offset * angle
        reach_g = point_reach(scenario, s, np.array([vehicle.centre_offset]))[0, 1:]
        gap_x = max(bounds.x_min + map_inset - centre[0], centre[0] - (bounds.x_max - map_inset), 0.0)
        gap_y = max(bounds.y_min + map_inset - centre[1], centre[1] - (bounds.y_max - map_inset), 0.0)
        short = math.hypot(gap_x, gap_y) - reach_g
        if (short > TOLERANCE * (1.0 + map_inset)).any():
            k = int(np.argmax(short > TOLERANCE * (1.0 + map_inset))) + 1
            return (
                f"the body's centre must be {map_inset:.6g} m inside the map from t = {times[1]:g} s on, "
                f"but at t = {times[k]:g} s it can be no closer than {short[k - 1]:.6g} m to that region"
            )
    return None
