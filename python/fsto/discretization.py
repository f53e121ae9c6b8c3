"""Stage 2's discretization of the kinematic bicycle (eq. 1a): one element map per scheme.

With ``a`` and ``omega`` held over an element of length ``h``, ``v`` and ``phi`` move linearly and
the other states follow the ODE. ``"rk4"`` integrates it with classical fourth-order Runge-Kutta in
``substeps`` equal steps, so that the nodes are the motion the vehicle makes to within
:attr:`fsto.OcpSettings.integration_tolerance`; ``"euler"`` is the paper's first-order explicit
step, whose nodes are not a motion any vehicle makes (P misses the next node by up to
``a h^2 / 2``). The same code builds the CasADi formulation (with CasADi's functions) and serves
the tests as the reference of the Rust solver's dynamics (with numpy's).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from fsto.model import FloatArray, Vehicle

Scheme = Literal["rk4", "euler"]
SCHEMES: tuple[Scheme, ...] = ("rk4", "euler")

# The most RK4 substeps an element gets; an element so long that this many miss the tolerance is
# an input error (fewer seconds per element fix it).
MAX_SUBSTEPS = 64


def element_map(
    state: Any,
    control: Any,
    h: Any,
    wheelbase: Any,
    scheme: Scheme,
    substeps: int,
    cos: Callable[[Any], Any] = np.cos,
    sin: Callable[[Any], Any] = np.sin,
    tan: Callable[[Any], Any] = np.tan,
) -> list[Any]:
    """The states ``[x, y, theta, v, phi]`` one element after ``state`` under ``control``
    ``[a, omega]``: numpy arrays (any shape, broadcast together) or CasADi symbols, with the
    matching ``cos``, ``sin`` and ``tan``."""
    x, y, theta, v, phi = (state[i] for i in range(5))
    a, omega = control[0], control[1]
    if scheme == "euler":
        return [x + h * v * cos(theta), y + h * v * sin(theta), theta + h * v * tan(phi) / wheelbase, v + h * a, phi + h * omega]
    d = h / substeps
    for _ in range(substeps):
        # The textbook RK4 step; v and phi are linear in time, so their stages are exact.
        v_mid, v_end, phi_mid, phi_end = v + a * d / 2, v + a * d, phi + omega * d / 2, phi + omega * d
        turn = (v * tan(phi) / wheelbase, v_mid * tan(phi_mid) / wheelbase, v_end * tan(phi_end) / wheelbase)
        headings = (theta, theta + d / 2 * turn[0], theta + d / 2 * turn[1], theta + d * turn[1])
        speeds = (v, v_mid, v_mid, v_end)
        weights = (1, 2, 2, 1)
        x = x + d / 6 * sum(w * s * cos(h_) for w, s, h_ in zip(weights, speeds, headings))
        y = y + d / 6 * sum(w * s * sin(h_) for w, s, h_ in zip(weights, speeds, headings))
        theta = theta + d / 6 * (turn[0] + 4 * turn[1] + turn[2])
        v, phi = v_end, phi_end
    return [x, y, theta, v, phi]


def rollout(start: FloatArray, controls: FloatArray, h: float, wheelbase: float, scheme: Scheme, substeps: int) -> FloatArray:
    """The nodes (elements + 1, 5) the scheme gives from ``start`` (5,) under ``controls`` (elements, 2)."""
    states = [np.asarray(start, dtype=np.float64)]
    for control in controls:
        states.append(np.array(element_map(states[-1], control, h, wheelbase, scheme, substeps), dtype=np.float64))
    return np.array(states)


def substeps_for(vehicle: Vehicle, h: float, tolerance: float) -> int:
    """The fewest RK4 substeps (a power of two) whose error over one element of ``h`` seconds stays below
    ``tolerance`` metres in P's position (and a tenth of it in radians of heading), over a spread
    of speeds, steering angles and controls within the vehicle's bounds, against 16 times as many
    substeps. Raises :class:`fsto.InvalidInputError` when even :data:`MAX_SUBSTEPS` do not."""
    return _substeps_for(vehicle.wheelbase, vehicle.v_max, vehicle.a_max, vehicle.phi_max, vehicle.omega_max, float(h), float(tolerance))


@functools.lru_cache(maxsize=256)
def _substeps_for(wheelbase: float, v_max: float, a_max: float, phi_max: float, omega_max: float, h: float, tolerance: float) -> int:
    from fsto.errors import InvalidInputError

    # Element starts and controls that keep v and phi within their bounds at both nodes.
    v0, a, phi0, omega = np.meshgrid(
        np.linspace(-v_max, v_max, 5),
        np.linspace(-a_max, a_max, 5),
        np.linspace(-phi_max, phi_max, 5),
        np.linspace(-omega_max, omega_max, 5),
        indexing="ij",
    )
    a = np.clip(a, (-v_max - v0) / h, (v_max - v0) / h)
    omega = np.clip(omega, (-phi_max - phi0) / h, (phi_max - phi0) / h)
    zeros = np.zeros_like(v0)
    state, control = [zeros, zeros, zeros, v0, phi0], [a, omega]
    substeps = 1
    while substeps <= MAX_SUBSTEPS:
        coarse = element_map(state, control, h, wheelbase, "rk4", substeps)
        fine = element_map(state, control, h, wheelbase, "rk4", 16 * substeps)
        position = float(np.hypot(coarse[0] - fine[0], coarse[1] - fine[1]).max())
        heading = float(np.abs(coarse[2] - fine[2]).max())
        if position <= tolerance and heading <= tolerance / 10:
            return substeps
        substeps *= 2
    raise InvalidInputError(
        f"OcpSettings.elements: an element of {h:g} s is too long to integrate to {tolerance:g} m with {MAX_SUBSTEPS} RK4 substeps; "
        "use more elements, or a larger OcpSettings.integration_tolerance"
    )
