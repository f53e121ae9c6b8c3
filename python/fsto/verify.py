"""An independent check of a trajectory against a scenario, with numpy alone.

It shares no code with the optimal control problem: it recomputes the explicit-Euler dynamics, the
bounds (1b)-(1e), the boundary conditions (3)-(4) and the collision constraints (2) in continuous
time, for every disc of the vehicle's footprint. Between nodes the rear-axle point and the heading
move linearly; the obstacles follow their true trajectories, sampled every ``sample_step`` seconds
at most. Between two samples the offset between a disc centre and an obstacle is its chord plus a
bow no larger than both paths' chord-error bounds,
and on a chord ``|p(s)|^2 >= min(|p_0|^2, |p_1|^2) - |p_1 - p_0|^2 / 4``: the reported
``certified_clearance`` is therefore a lower bound on the true minimum clearance, not an estimate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import cast

import numpy as np

from fsto.model import FloatArray, Scenario


@dataclass(frozen=True)
class Tolerances:
    """``sample_step`` (s) is the spacing of the collision samples, widened where the horizon
    would need more than ``max_samples``: the certified clearance stays a lower bound at any
    spacing, only looser, and an hour-long horizon then costs milliseconds instead of 180,000
    samples (0.1 s and more)."""

    dynamics: float = 1e-6
    bounds: float = 1e-7
    boundary: float = 1e-6
    clearance: float = 0.0
    sample_step: float = 0.02
    max_samples: int = 20_000


@dataclass(frozen=True)
class Verification:
    """Worst violation of each requirement (0 when met) and the clearance figures, in SI units.

    ``min_clearance`` is the least sampled clearance (at ``min_clearance_time``), ``certified_clearance``
    a lower bound on the true least clearance between nodes, ``node_clearance`` the least clearance at
    the nodes alone: the paper's feasibility test, reported for comparison and not used to pass.

    Figures that do not exist are ``None``: clearances without obstacles, everything when the
    trajectory holds a NaN or an infinity.
    """

    passed: bool
    failures: tuple[str, ...]
    dynamics_residual: float | None = None
    bound_violation: float | None = None
    boundary_violation: float | None = None
    map_violation: float | None = None
    min_clearance: float | None = None
    min_clearance_time: float | None = None
    min_clearance_obstacle: int | None = None
    certified_clearance: float | None = None
    node_clearance: float | None = None
    samples: int = 0

    def to_dict(self) -> dict[str, object]:
        data = asdict(self)
        data["failures"] = list(self.failures)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> Verification:
        values = dict(data)
        values["failures"] = tuple(cast("list[str]", data["failures"]))
        return cls(**values)  # type: ignore[arg-type]


def verify(
    scenario: Scenario,
    t: FloatArray,
    states: FloatArray,
    controls: FloatArray,
    *,
    require_in_map: bool = True,
    terminal_safety: float = 0.0,
    tolerances: Tolerances = Tolerances(),
) -> Verification:
    """Checks ``states`` (nodes, 5: x, y, theta, v, phi) at times ``t`` and ``controls`` (nodes - 1,
    2: a, omega) held over each element. The controls at t_f are the goal's by definition.

    With ``terminal_safety`` (s) it also drives the vehicle on past t_f, braking at ``a_max`` with
    the steering held (:func:`braking_states`), and requires that motion to stay clear of the
    obstacles' predicted paths for that many seconds (failure ``terminal safety``).

    Driving straight at 1 m/s past a parked obstacle: both nodes are clear, the motion between
    them is not.

    >>> import numpy as np
    >>> from fsto import ConstantVelocity, MapBounds, Obstacle, Scenario, State, verify
    >>> scenario = Scenario(MapBounds(-5, 20, -5, 5), 10.0, State(0, 0, v=1), State(10, 0, v=1),
    ...                     (Obstacle(0.5, ConstantVelocity((5.707, 0.0))),))
    >>> states = np.array([[0, 0, 0, 1, 0], [10, 0, 0, 1, 0]], dtype=float)
    >>> report = verify(scenario, np.array([0.0, 10.0]), states, np.zeros((1, 2)))
    >>> report.failures, round(report.min_clearance, 3), round(report.min_clearance_time, 2)
    (('collision',), -2.5, 5.0)
    """
    vehicle, start, goal = scenario.vehicle, scenario.start, scenario.goal
    t, states, controls = (np.asarray(a, dtype=np.float64) for a in (t, states, controls))
    if states.shape != (len(t), 5) or controls.shape != (len(t) - 1, 2) or len(t) < 2:
        raise ValueError(f"shapes do not fit: t {t.shape}, states {states.shape}, controls {controls.shape}")
    failures: list[str] = []
    if not (np.isfinite(states).all() and np.isfinite(controls).all()):
        return Verification(False, ("not finite",))

    x, y, theta, v, phi = states.T
    a, omega = controls.T
    h = np.diff(t)
    if (h <= 0).any() or abs(t[0]) > 1e-12 or abs(t[-1] - scenario.horizon) > 1e-9 * max(1.0, scenario.horizon):
        failures.append("time grid")
    predicted = np.column_stack([
        x[:-1] + h * v[:-1] * np.cos(theta[:-1]),
        y[:-1] + h * v[:-1] * np.sin(theta[:-1]),
        theta[:-1] + h * v[:-1] * np.tan(phi[:-1]) / vehicle.wheelbase,
        v[:-1] + h * a,
        phi[:-1] + h * omega,
    ])
    dynamics = float(np.abs(states[1:] - predicted).max())
    if dynamics > tolerances.dynamics:
        failures.append("dynamics")

    excess = [np.abs(v) - vehicle.v_max, np.abs(phi) - vehicle.phi_max, np.abs(a) - vehicle.a_max, np.abs(omega) - vehicle.omega_max]
    bound = max(0.0, max(float(e.max()) for e in excess))
    if bound > tolerances.bounds:
        failures.append("bounds")

    initial = np.array([x[0] - start.x, y[0] - start.y, theta[0] - start.theta, v[0] - start.v, phi[0] - start.phi, a[0] - start.a, omega[0] - start.omega])
    terminal = np.array([v[-1] - goal.v, phi[-1] - goal.phi])
    boundary = float(np.abs(np.concatenate([initial, terminal])).max())
    if boundary > tolerances.boundary:
        failures.append("boundary conditions")

    step = max(tolerances.sample_step, (t[-1] - t[0]) / max(1, tolerances.max_samples))
    times, mixed = dense_states(t, states, step)
    offsets, radius = vehicle.footprint()
    bounds = scenario.map
    gx, gy = _disc_centre(mixed, vehicle.centre_offset)
    outside = np.maximum.reduce([bounds.x_min - gx, gx - bounds.x_max, bounds.y_min - gy, gy - bounds.y_max])
    map_violation = max(0.0, float(outside.max()))
    if require_in_map and map_violation > tolerances.bounds:
        failures.append("map")

    clearance: tuple[float | None, float | None, int | None, float | None] = (None, None, None, None)
    node_clearance = None
    if scenario.obstacles:
        clearance = footprint_clearance(scenario, times, mixed)
        if clearance[3] < -tolerances.clearance:
            failures.append("collision")
        at_nodes = scenario.obstacle_positions(t)
        obstacle_radii = np.array([o.radius for o in scenario.obstacles])[:, None]
        for offset in offsets:
            gx, gy = _disc_centre(states, offset)
            gap = np.hypot(gx - at_nodes[..., 0], gy - at_nodes[..., 1]) - radius - obstacle_radii
            node_clearance = min(float(gap.min()), np.inf if node_clearance is None else node_clearance)
        if terminal_safety > 0 and braking_clearance(scenario, states[-1], terminal_safety, tolerances.sample_step) < -tolerances.clearance:
            failures.append("terminal safety")
    return Verification(
        not failures, tuple(failures), dynamics, bound, boundary, map_violation, *clearance,
        node_clearance=node_clearance, samples=len(times),
    )


def braking_states(scenario: Scenario, final: FloatArray, duration: float, step: float) -> tuple[FloatArray, FloatArray]:
    """The vehicle after t_f: from state ``final`` it brakes at ``a_max`` to a stop with the
    steering held, integrated exactly on the arc; returns times after t_f, every ``step`` at most
    over ``duration``, and the states (samples, 5) there."""
    vehicle = scenario.vehicle
    x0, y0, theta0, v0, phi = (float(value) for value in final)
    after = np.linspace(0.0, duration, max(2, int(np.ceil(duration / step)) + 1))
    stop = abs(v0) / vehicle.a_max
    moving = np.minimum(after, stop)
    speed = np.sign(v0) * np.maximum(0.0, abs(v0) - vehicle.a_max * after)
    travelled = np.sign(v0) * (abs(v0) * moving - vehicle.a_max * moving**2 / 2.0)
    turn = np.tan(phi) / vehicle.wheelbase * travelled
    theta = theta0 + turn
    # The chord of an arc of length s turning by d: s sinc(d / 2) along the mean heading, which
    # stays exact as the curvature goes to 0 (numpy's sinc is sin(pi x) / (pi x)).
    chord = travelled * np.sinc(turn / (2 * np.pi))
    x, y = x0 + chord * np.cos(theta0 + turn / 2), y0 + chord * np.sin(theta0 + turn / 2)
    return after, np.column_stack([x, y, theta, speed, np.full_like(after, phi)])


def braking_clearance(scenario: Scenario, final: FloatArray, duration: float, step: float) -> float:
    """Certified least clearance from the obstacles of the vehicle braking from state ``final`` at
    t_f (:func:`braking_states`) over the next ``duration`` seconds."""
    after, braking = braking_states(scenario, final, duration, step)
    # P drives an arc, not a chord, between braking samples: its chord error is added.
    arc_bow = float(np.abs(np.diff(braking[:, 2])).max()) * float(np.hypot(*np.diff(braking[:, :2], axis=0).T).max()) / 8.0
    return footprint_clearance(scenario, scenario.horizon + after, braking, arc_bow)[3]


def footprint_clearance(scenario: Scenario, times: FloatArray, states: FloatArray, path_bow: float = 0.0) -> tuple[float, float, int, float]:
    """Clearance of the vehicle's footprint from the obstacles along densely sampled ``states``
    (P and heading linear between samples, or P within ``path_bow`` of its chord): the least
    sampled clearance, its time and obstacle, and the certified lower bound on the least
    clearance between samples (see the module)."""
    offsets, radius = scenario.vehicle.footprint()
    worst: tuple[float, float, int, float] | None = None
    certified = np.inf
    turn = np.abs(np.diff(states[:, 2]))
    for offset in offsets:
        gx, gy = _disc_centre(states, offset)
        found = _clearance(scenario, times, gx, gy, abs(offset) * turn**2 / 8.0 + path_bow, radius)
        certified = min(certified, found[3])
        if worst is None or found[0] < worst[0]:
            worst = found
    assert worst is not None
    return worst[0], worst[1], worst[2], float(certified)


def dense_states(t: FloatArray, states: FloatArray, sample_step: float) -> tuple[FloatArray, FloatArray]:
    """The states at times at most ``sample_step`` apart (nodes included), everything linear
    between nodes: the motion the verifier checks."""
    pieces = np.maximum(1, np.ceil(np.diff(t) / sample_step).astype(int))
    element = np.append(np.repeat(np.arange(len(t) - 1), pieces), len(t) - 2)
    # Sample i of element k sits i / pieces[k] of the way along it; the last sample ends the last element.
    first = np.concatenate([[0], np.cumsum(pieces)[:-1]])
    index = np.arange(len(element) - 1)
    fraction = np.append((index - first[element[:-1]]) / pieces[element[:-1]], 1.0)
    start, end = states[element], states[element + 1]
    mixed = start + fraction[:, None] * (end - start)
    times = t[element] + fraction * (t[element + 1] - t[element])
    return times, mixed


def _disc_centre(states: FloatArray, offset: float) -> tuple[FloatArray, FloatArray]:
    return states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])


def _clearance(
    scenario: Scenario, times: FloatArray, gx: FloatArray, gy: FloatArray, ego_bow: FloatArray, radius: float
) -> tuple[float, float, int, float]:
    positions = scenario.obstacle_positions(times)
    longest = float(np.diff(times).max())
    radii = np.array([obstacle.radius for obstacle in scenario.obstacles])[:, None]
    # The chord-error bounds grow with the step, so the longest step bounds every interval.
    bows = np.array([obstacle.trajectory.interpolation_error(longest) for obstacle in scenario.obstacles])[:, None]
    rx, ry = gx[None, :] - positions[:, :, 0], gy[None, :] - positions[:, :, 1]
    squared = rx * rx + ry * ry
    # Per obstacle the least of the gap to each sample's centre, which the radii shift alike.
    nearest = np.argmin(squared, axis=1)
    gaps = np.sqrt(squared[np.arange(len(radii)), nearest]) - radius - radii[:, 0]
    obstacle = int(np.argmin(gaps))
    drx, dry = rx[:, 1:] - rx[:, :-1], ry[:, 1:] - ry[:, :-1]
    low = np.minimum(squared[:, :-1], squared[:, 1:])
    low -= (drx * drx + dry * dry) / 4.0
    np.sqrt(np.maximum(low, 0.0, out=low), out=low)
    low -= ego_bow
    certified = float((low.min(axis=1) - bows[:, 0] - radius - radii[:, 0]).min())
    return float(gaps[obstacle]), float(times[nearest[obstacle]]), obstacle, certified
