"""Brute-force references for the motion and its clearance: the kinematic bicycle integrated by
textbook RK4 in tiny steps, and clearances taken at every one of them. Slow and plain on purpose,
and sharing no code with fsto's motion, discretization or verifier, they are the oracles those are
tested against; ``every_sample_clearance`` alone is the verifier's clearance without its
screening, the oracle of that screening."""

from __future__ import annotations

import math

import numpy as np

from fsto import Scenario, Trajectory
from fsto.model import FloatArray
from fsto.verify import _chord_bound, _segment_distance


def exact_motion(t: FloatArray, start: FloatArray, controls: FloatArray, wheelbase: float, step: float) -> tuple[FloatArray, FloatArray]:
    """The states (samples, 5) of the kinematic bicycle from ``start`` with ``controls`` held over
    the elements of ``t``, at times at most ``step`` apart (every node among them)."""
    x, y, theta, v, phi = (float(value) for value in start)
    times, states = [float(t[0])], [(x, y, theta, v, phi)]
    for k in range(len(t) - 1):
        a, omega = (float(value) for value in controls[k])
        pieces = max(1, math.ceil((t[k + 1] - t[k]) / step))
        d = (t[k + 1] - t[k]) / pieces

        def rate(z: tuple[float, float, float, float, float], a: float = a, omega: float = omega) -> tuple[float, ...]:
            return (z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), z[3] * math.tan(z[4]) / wheelbase, a, omega)

        for piece in range(pieces):
            z = (x, y, theta, v, phi)
            k1 = rate(z)
            k2 = rate(tuple(zi + d / 2 * ki for zi, ki in zip(z, k1)))  # type: ignore[arg-type]
            k3 = rate(tuple(zi + d / 2 * ki for zi, ki in zip(z, k2)))  # type: ignore[arg-type]
            k4 = rate(tuple(zi + d * ki for zi, ki in zip(z, k3)))  # type: ignore[arg-type]
            x, y, theta, v, phi = (zi + d / 6 * (p + 2 * q + 2 * r + s) for zi, p, q, r, s in zip(z, k1, k2, k3, k4))
            times.append(float(t[k]) + (piece + 1) * d)
            states.append((x, y, theta, v, phi))
    return np.array(times), np.array(states)


def centre_clearance(scenario: Scenario, times: FloatArray, gx: FloatArray, gy: FloatArray, radius: float | None = None) -> float:
    """Least clearance between a disc (the covering circle unless ``radius`` says otherwise)
    centred at (gx, gy) and every obstacle on its true path, at ``times``."""
    positions = scenario.obstacle_positions(times)
    radius = scenario.vehicle.radius if radius is None else radius
    return min(float((np.hypot(gx - p[:, 0], gy - p[:, 1]) - radius - o.radius).min()) for o, p in zip(scenario.obstacles, positions))


def footprint_clearance(scenario: Scenario, times: FloatArray, states: FloatArray) -> float:
    """Least clearance of every footprint disc along ``states`` at ``times``."""
    offsets, radius = scenario.vehicle.footprint()
    return min(
        centre_clearance(scenario, times, states[:, 0] + d * np.cos(states[:, 2]), states[:, 1] + d * np.sin(states[:, 2]), radius)
        for d in offsets
    )


def motion_clearance(scenario: Scenario, t: FloatArray, start: FloatArray, controls: FloatArray, step: float) -> float:
    """Least clearance of the footprint along the exact motion, sampled every ``step`` at most: it
    can only overstate the true least clearance, by less the finer the step."""
    times, states = exact_motion(t, start, controls, scenario.vehicle.wheelbase, step)
    return footprint_clearance(scenario, times, states)


def body_clearance(scenario: Scenario, t: FloatArray, start: FloatArray, controls: FloatArray, step: float) -> float:
    """Least clearance of the rectangular body itself (points of its outline) along the exact
    motion, every obstacle on its true path."""
    vehicle = scenario.vehicle
    times, states = exact_motion(t, start, controls, vehicle.wheelbase, step)
    x, y, theta = (states[:, i][:, None] for i in range(3))
    along = np.linspace(-vehicle.rear_hang, vehicle.wheelbase + vehicle.front_hang, 15)
    across = np.linspace(-vehicle.width / 2, vehicle.width / 2, 7)
    outline = np.array([(a, c) for a in along for c in across if a in (along[0], along[-1]) or c in (across[0], across[-1])])
    bx = x + outline[:, 0] * np.cos(theta) - outline[:, 1] * np.sin(theta)
    by = y + outline[:, 0] * np.sin(theta) + outline[:, 1] * np.cos(theta)
    positions = scenario.obstacle_positions(times)
    return min(float((np.hypot(bx - p[:, None, 0], by - p[:, None, 1]) - o.radius).min()) for o, p in zip(scenario.obstacles, positions))


def trajectory_clearance(scenario: Scenario, trajectory: Trajectory, step: float, body: bool = False) -> float:
    """:func:`motion_clearance` (or with ``body``, :func:`body_clearance`) of a trajectory's motion."""
    measure = body_clearance if body else motion_clearance
    return measure(scenario, trajectory.t, trajectory.states[0], trajectory.controls, step)


def every_sample_clearance(
    scenario: Scenario, times: FloatArray, states: FloatArray, bows: FloatArray, positions: FloatArray, breakpoints_sampled: bool = False
) -> tuple[float, float, int, float]:
    """fsto.verify.footprint_clearance without its screening: every sample of every obstacle
    evaluated at once, the same figures from the same formulas (and the verifier's own chord
    distance): the oracle of the screening, not of the certificate, which the others here are."""
    offsets, radius = scenario.vehicle.footprint()
    obstacles = scenario.obstacles
    radii = np.array([obstacle.radius for obstacle in obstacles])[:, None] + radius
    steps = np.diff(times)
    if breakpoints_sampled:
        obstacle_bows = np.array([o.trajectory.acceleration_bound() for o in obstacles])[:, None] * (steps**2 / 8.0)[None, :]
    else:
        obstacle_bows = np.stack([o.trajectory.chord_errors(times[:-1], times[1:]) for o in obstacles])
    # How far each offset can move over an interval: the disc's and the obstacle's travel.
    obstacle_travel = np.array([o.trajectory.speed_bound() for o in obstacles])[:, None] * steps[None, :]
    worst: tuple[float, float, int, float] | None = None
    certified = np.inf
    for offset, bow in zip(offsets, bows):
        gx, gy = states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])
        rx, ry = gx[None, :] - positions[:, :, 0], gy[None, :] - positions[:, :, 1]
        distance = np.sqrt(rx * rx + ry * ry)
        nearest = np.argmin(distance, axis=1)
        gaps = distance[np.arange(len(radii)), nearest] - radii[:, 0]
        obstacle = int(np.argmin(gaps))
        if worst is None or gaps[obstacle] < worst[0]:
            worst = (float(gaps[obstacle]), float(times[nearest[obstacle]]), obstacle, 0.0)
        # A chord's distance from the origin lies between its nearer end's distance and that less
        # half its length: only the chords whose lower end could be the least need it exactly.
        margin = bow[None, :] + obstacle_bows + radii
        nearer = np.minimum(distance[:, :-1], distance[:, 1:]) - margin
        travel = np.hypot(np.diff(gx), np.diff(gy))[None, :] + obstacle_travel
        candidates = np.nonzero(nearer - travel / 2.0 <= nearer.min())
        chords = _segment_distance(rx[:, :-1][candidates], ry[:, :-1][candidates], rx[:, 1:][candidates], ry[:, 1:][candidates])
        certified = min(certified, float((chords - margin[candidates]).min()))
    assert worst is not None
    return worst[0], worst[1], worst[2], float(certified)


def every_sample_static_clearance(scenario: Scenario, states: FloatArray, bows: FloatArray) -> float:
    """fsto.verify.static_clearance without its screening: every sample against every piece, by
    the same bound (the oracle of the screening)."""
    offsets, radius = scenario.vehicle.footprint()
    least = math.inf
    for offset, bow in zip(offsets, bows):
        gx, gy = states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])
        distance = scenario.static.distance(gx, gy)  # (samples, pieces)
        chord = np.hypot(np.diff(gx), np.diff(gy))[:, None]
        least = min(least, float((_chord_bound(distance[:-1], distance[1:], chord) - bow[:, None] - radius).min()))
    return least


def boundary_distance(vertices: FloatArray, x: FloatArray, y: FloatArray, samples: int = 400) -> FloatArray:
    """Signed distance of the points from a convex polygon by brute force: its boundary sampled
    ``samples`` times per edge, the sign from the edges' cross products. It overstates the
    distance by at most half the spacing of the samples."""
    vertices = np.asarray(vertices, dtype=np.float64)
    area = np.sum(vertices[:, 0] * np.roll(vertices[:, 1], -1) - np.roll(vertices[:, 0], -1) * vertices[:, 1])
    if area < 0:
        vertices = vertices[::-1]
    edges = np.roll(vertices, -1, axis=0) - vertices
    boundary = (vertices[None] + np.linspace(0.0, 1.0, samples)[:, None, None] * edges[None]).reshape(-1, 2)
    distance = np.min(np.hypot(x[:, None] - boundary[None, :, 0], y[:, None] - boundary[None, :, 1]), axis=1)
    cross = edges[None, :, 0] * (y[:, None] - vertices[None, :, 1]) - edges[None, :, 1] * (x[:, None] - vertices[None, :, 0])
    result: FloatArray = np.where((cross >= 0).all(axis=1), -distance, distance)
    return result


def motion_static_clearance(scenario: Scenario, t: FloatArray, start: FloatArray, controls: FloatArray, step: float) -> float:
    """Least clearance of the footprint along the exact motion, sampled every ``step`` at most, from
    every static piece measured by :func:`boundary_distance`: at or above the true least."""
    _, states = exact_motion(t, start, controls, scenario.vehicle.wheelbase, step)
    offsets, radius = scenario.vehicle.footprint()
    least = math.inf
    for offset in offsets:
        gx, gy = states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])
        lower = [np.hypot(gx - cx, gy - cy) - reach - radius for cx, cy, reach in scenario.static.circles()]
        # Every 64th sample first: the least found there bounds the rest from above, so the pass
        # over every sample measures only those whose bounding circle comes nearer, and of those
        # finely only the ones a coarse boundary (16 samples an edge, at most half its spacing
        # below the fine figure) does not already rule out.
        for stride in (64, 1):
            for piece, bound in zip(scenario.static.pieces(), lower):
                near = np.nonzero(bound[::stride] < least)[0]
                if not len(near):
                    continue
                x, y = gx[::stride][near], gy[::stride][near]
                edges = np.hypot(*(np.roll(piece.vertices, -1, axis=0) - piece.vertices).T)
                coarse = boundary_distance(piece.vertices, x, y, samples=16) - edges.max() / 30.0
                close = coarse - radius < least
                if close.any():
                    least = min(least, float((boundary_distance(piece.vertices, x[close], y[close]) - radius).min()))
    return least
