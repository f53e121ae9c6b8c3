"""Proofs, before any solver runs, that no plan of a scenario can pass the verifier.

A plan holds its controls over each element, the first element's at the start's ``a`` and
``omega`` (eq. 3). Its speed then stays within ``min(v_max, |v_0 + a_0 t|)`` over the first
element and grows by at most ``a_max`` per second after it, so P travels at most ``s(t)``, the
integral of that bound; the heading turns by at most ``s(t) tan(phi_max) / L``, and a point d ahead
of P moves by at most ``s(t) + |d| min(2, s(t) tan(phi_max) / L)``. These bounds hold for the
motion itself, in continuous time, whatever the discretization.

Three findings make every plan fail: an end speed or steering angle the bounded controls cannot
reach by t_f; an instant at which a footprint disc cannot get as far as ``R + r`` from an
obstacle, however the vehicle moves; and with terminal safety, an instant after t_f at which a
disc braking from wherever it can be at t_f cannot. The requirements are the verifier's, not the
optimal control problem's (whose rows keep larger distances, and whose map inset a vehicle parked
at the map's edge cannot meet): a problem is ``infeasible`` only when the vehicle truly cannot
make it, and is reported at once instead of being handed to a solver.
"""

from __future__ import annotations

import math

import numpy as np

from fsto.model import FloatArray, Scenario

# A requirement counts as out of reach only when it misses by more than this (relative and in
# metres), so that a conflict is a proof, not a rounding artefact.
TOLERANCE = 1e-9


def travel(scenario: Scenario, times: FloatArray) -> FloatArray:
    """The most P can travel from the start by each node of ``times`` (equally spaced from 0)."""
    vehicle, start = scenario.vehicle, scenario.start
    h = float(times[1] - times[0])
    # The first element's speed is v_0 + a_0 s exactly; |v| is convex in s, so its ends bound it.
    first = min(vehicle.v_max, max(abs(start.v), abs(start.v + h * start.a)))
    # From node k >= 1 on, the speed starts within b_k and grows by a_max per second, up to v_max.
    begin = np.minimum(vehicle.v_max, abs(start.v + h * start.a) + vehicle.a_max * h * np.arange(len(times) - 2))
    until_cap = np.clip((vehicle.v_max - begin) / vehicle.a_max, 0.0, h)
    later = begin * until_cap + vehicle.a_max * until_cap**2 / 2.0 + vehicle.v_max * (h - until_cap)
    return np.concatenate([[0.0, h * first], h * first + np.cumsum(later)])


def point_reach(scenario: Scenario, distance_travelled: FloatArray, offsets: FloatArray) -> FloatArray:
    """The most each point ``offsets`` ahead of P can move when P travels ``distance_travelled``:
    shape (points, samples)."""
    vehicle = scenario.vehicle
    turn = np.minimum(2.0, distance_travelled * math.tan(vehicle.phi_max) / vehicle.wheelbase)
    reach: FloatArray = distance_travelled[None, :] + np.abs(offsets)[:, None] * turn[None, :]
    return reach


def first_conflict(
    scenario: Scenario, times: FloatArray, positions: FloatArray, terminal_positions: FloatArray | None, terminal_safety: float
) -> str | None:
    """Why no plan on the nodes ``times`` passes the verifier, or None when this proves nothing.

    ``positions`` (obstacles, nodes, 2) are the obstacles at the nodes; ``terminal_positions``
    (obstacles, samples, 2), with terminal safety, at instants spread over
    ``[t_f, t_f + terminal_safety]``."""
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
    if not scenario.obstacles:
        return None
    s = travel(scenario, times)
    offsets, radius = vehicle.footprint()
    reach = point_reach(scenario, s, offsets)
    angle = np.array([math.cos(start.theta), math.sin(start.theta)])
    origins = np.array([start.x, start.y])[None, :] + offsets[:, None] * angle[None, :]
    required = radius + scenario.obstacle_radii()
    # (where, instants, obstacle places, how far each disc can get by then)
    checks = [("", times, positions, reach)]
    if terminal_positions is not None and terminal_positions.shape[1]:
        # Braking from v_f at a_max, P travels v_f^2 / (2 a_max) and a disc d ahead of it at most
        # that times sqrt(1 + (d tan(phi_f) / L)^2), wherever the vehicle is at t_f.
        braking = goal.v**2 / (2.0 * vehicle.a_max) * np.sqrt(1.0 + (offsets * math.tan(abs(goal.phi)) / vehicle.wheelbase) ** 2)
        instants = scenario.horizon + np.linspace(0.0, terminal_safety, terminal_positions.shape[1])
        after = np.repeat(reach[:, -1:] + braking[:, None], len(instants), axis=1)
        checks.append((" braking after t_f", instants, terminal_positions, after))
    for when, instants, places, reachable in checks:
        # (discs, obstacles, instants): the farthest a disc centre can get from the obstacle's centre.
        gaps = places[None, :, :, :] - origins[:, None, None, :]
        farthest = np.sqrt(gaps[..., 0] ** 2 + gaps[..., 1] ** 2) + reachable[:, None, :]
        missing = required[None, :, None] - farthest > TOLERANCE * (1.0 + required[None, :, None])
        if missing.any():
            disc, obstacle, sample = (int(i) for i in np.argwhere(missing)[0])
            return (
                f"footprint disc {disc}{when} must keep {required[obstacle]:.6g} m from obstacle {obstacle}'s centre "
                f"at t = {instants[sample]:g} s, but no motion from the start gets it farther than {farthest[disc, obstacle, sample]:.6g} m"
            )
    return None
