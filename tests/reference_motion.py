"""A numpy reference of ``fsto.motion``'s core (``rust/src/motion.rs``), used as its oracle: the
same quadrature, written with whole-array operations and global running sums instead of loops."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from fsto.model import FloatArray

# Three-point Gauss-Legendre on [0, 1], exact for polynomials of degree 5, and the integrals from
# 0 to each node of the quadratic through values at the nodes (row: node, column: value).
_NODES = np.array([0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0])
_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0


def _partial_integrals() -> FloatArray:
    rows = np.empty((3, 3))
    for k in range(3):
        basis = np.poly1d([1.0])
        for other in np.delete(_NODES, k):
            basis *= np.poly1d([1.0, -other]) / (_NODES[k] - other)
        antiderivative = basis.integ()
        rows[:, k] = antiderivative(_NODES) - antiderivative(0.0)
    return rows


_PARTIAL = _partial_integrals()

# The longest interval, and the most the heading or the steering angle may turn over one.
MAX_STEP = 0.25
MAX_TURN = 0.1


def integration_step(states: FloatArray, controls: FloatArray, wheelbase: float) -> float:
    """The longest interval the quadrature takes for a motion through ``states`` (nodes, 5) under
    ``controls``: at most :data:`MAX_STEP`, and short enough that neither the heading nor the
    steering angle turns by more than :data:`MAX_TURN` over it."""
    rate = float(np.max(np.abs(states[:, 3] * np.tan(states[:, 4]))) / wheelbase)
    steer = float(np.max(np.abs(controls[:, 1]), initial=0.0))
    return min(MAX_STEP, MAX_TURN / max(rate, steer, 1e-12))


def increments(
    v: FloatArray, phi: FloatArray, a: FloatArray, omega: FloatArray, length: FloatArray, wheelbase: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Over intervals of ``length`` seconds that start at speed ``v`` and steering angle ``phi``
    with ``a`` and ``omega`` held: the turn of the heading and P's displacement along and across
    the interval's first heading (1-D arrays of one length)."""
    s = length[:, None] * _NODES
    speed = v[:, None] + a[:, None] * s
    rate = speed * np.tan(phi[:, None] + omega[:, None] * s) / wheelbase
    # Sums over the three nodes written out: numpy's matrix product is slow on so short an axis.
    first, middle, last = rate[:, 0], rate[:, 1], rate[:, 2]
    heading = length[:, None] * (first[:, None] * _PARTIAL[:, 0] + middle[:, None] * _PARTIAL[:, 1] + last[:, None] * _PARTIAL[:, 2])
    along, across = speed * np.cos(heading), speed * np.sin(heading)
    w0, w1, w2 = _WEIGHTS
    return (
        length * (w0 * first + w1 * middle + w2 * last),
        length * (w0 * along[:, 0] + w1 * along[:, 1] + w2 * along[:, 2]),
        length * (w0 * across[:, 0] + w1 * across[:, 1] + w2 * across[:, 2]),
    )


def sample_times(t: FloatArray, step: float, extra: FloatArray | None = None) -> FloatArray:
    """Sample times at most ``step`` apart within every element of the node times ``t``, the nodes
    and any ``extra`` times within the horizon included."""
    pieces = np.maximum(1, np.ceil(np.diff(t) / step - 1e-9).astype(int))
    element = np.repeat(np.arange(len(t) - 1), pieces)
    first = np.concatenate([[0], np.cumsum(pieces)[:-1]])
    fraction = (np.arange(len(element)) - first[element]) / pieces[element]
    times = np.append(t[element] + fraction * (t[element + 1] - t[element]), t[-1])
    if extra is not None and len(extra):
        inside = extra[(extra > t[0]) & (extra < t[-1])]
        times = np.union1d(times, inside)
    return times


def replay(t: FloatArray, start: FloatArray, controls: FloatArray, wheelbase: float, times: FloatArray) -> FloatArray:
    """The states (len(times), 5) of the motion from ``start`` (x, y, theta, v, phi at t[0]) under
    ``controls`` (elements, 2) held over the elements of the node times ``t``, at ``times``
    (increasing, from t[0] to t[-1], every node among them)."""
    h = np.diff(t)
    v_nodes = start[3] + np.concatenate([[0.0], np.cumsum(h * controls[:, 0])])
    phi_nodes = start[4] + np.concatenate([[0.0], np.cumsum(h * controls[:, 1])])
    step = integration_step(np.column_stack([np.zeros((len(t), 3)), v_nodes, phi_nodes]), controls, wheelbase)
    asked = times
    if np.diff(times).max() > step:
        times = sample_times(t, step, times)
    element, offset, turn, along, across = _intervals(t, v_nodes, phi_nodes, controls, wheelbase, times)
    # The heading and P accumulate over every interval from the start.
    theta = start[2] + np.concatenate([[0.0], np.cumsum(turn)])
    cos, sin = np.cos(theta[:-1]), np.sin(theta[:-1])
    x = start[0] + np.concatenate([[0.0], np.cumsum(cos * along - sin * across)])
    y = start[1] + np.concatenate([[0.0], np.cumsum(sin * along + cos * across)])
    # The last sample is t[-1], the end of the last element.
    element, offset = np.append(element, len(t) - 2), np.append(offset, h[-1])
    states = np.column_stack(
        [x, y, theta, v_nodes[element] + controls[element, 0] * offset, phi_nodes[element] + controls[element, 1] * offset]
    )
    return states if times is asked else states[np.searchsorted(times, asked)]


def element_ends(t: FloatArray, states: FloatArray, controls: FloatArray, wheelbase: float) -> FloatArray:
    """Where each element's motion from its own node in ``states`` (nodes, 5) ends: (elements, 5)."""
    times = sample_times(t, integration_step(states, controls, wheelbase))
    element, _, turn, along, across = _intervals(t, states[:, 3], states[:, 4], controls, wheelbase, times)
    # Sums that restart where an element starts: each row's running sum less the sum before its element.
    first = np.searchsorted(times, t[:-1])

    def within(values: FloatArray) -> FloatArray:
        sums = np.concatenate([[0.0], np.cumsum(values)])
        running: FloatArray = sums[:-1] - sums[first][element]
        return running

    theta = states[element, 2] + within(turn)
    cos, sin = np.cos(theta), np.sin(theta)
    dx, dy = cos * along - sin * across, sin * along + cos * across
    x, y = states[element, 0] + within(dx) + dx, states[element, 1] + within(dy) + dy
    last = np.append(first[1:], len(times) - 1) - 1
    h = np.diff(t)
    return np.column_stack(
        [x[last], y[last], (theta + turn)[last], states[:-1, 3] + h * controls[:, 0], states[:-1, 4] + h * controls[:, 1]]
    )


def _intervals(
    t: FloatArray, v_nodes: FloatArray, phi_nodes: FloatArray, controls: FloatArray, wheelbase: float, times: FloatArray
) -> tuple[npt.NDArray[np.intp], FloatArray, FloatArray, FloatArray, FloatArray]:
    """Each interval between samples: its element, its start's offset into it, and its turn and
    displacement (:func:`increments`) from the element's speed and steering at its start."""
    element = np.clip(np.searchsorted(t, times[:-1], side="right") - 1, 0, len(t) - 2)
    a, omega = controls[element, 0], controls[element, 1]
    offset = times[:-1] - t[element]
    turn, along, across = increments(
        v_nodes[element] + a * offset, phi_nodes[element] + omega * offset, a, omega, np.diff(times), wheelbase
    )
    return element, offset, turn, along, across
