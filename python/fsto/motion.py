"""The motion a plan describes: the kinematic bicycle of eq. (1a), integrated from a start state
with the controls ``a`` and ``omega`` held over each element.

``v`` and ``phi`` move linearly within an element. The heading then turns by the integral of the
known rate ``v tan(phi) / L``, and P moves by the integrals of ``v cos(theta)`` and
``v sin(theta)``. Over each interval the core (``rust/src/motion.rs``) takes those integrals by
three-point Gauss-Legendre quadrature, with the heading at the quadrature nodes from the quadratic
through the turn rate there. Intervals never span a node, where the controls change, and are at
most 0.25 s long, and short enough that neither the heading nor the steering angle turns by more
than 0.1 rad over one: there the error is about 1e-10 m per interval for the paper's vehicle, far
below the verifier's tolerances. Nothing here is shared with Stage 2's discretization
(:mod:`fsto.discretization`): the verifier checks the solver's nodes against this.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fsto import _core
from fsto.model import FloatArray


def sample_times(t: FloatArray, step: float, extra: FloatArray | None = None) -> FloatArray:
    """Sample times at most ``step`` apart within every element of the node times ``t``, the nodes
    and any ``extra`` times within the horizon included."""
    times: FloatArray = _core.sample_times(t, step, extra)
    return times


def replay(t: FloatArray, start: FloatArray, controls: FloatArray, wheelbase: float, times: FloatArray) -> FloatArray:
    """The states (len(times), 5) of the motion from ``start`` (x, y, theta, v, phi at t[0]) under
    ``controls`` (elements, 2) held over the elements of the node times ``t``, at ``times``
    (increasing, from t[0] to t[-1], every node among them)."""
    states: FloatArray = _core.replay(t, start, controls, wheelbase, times)
    return states


def element_ends(t: FloatArray, states: FloatArray, controls: FloatArray, wheelbase: float) -> FloatArray:
    """Where each element's motion from its own node in ``states`` (nodes, 5) ends: (elements, 5)."""
    ends: FloatArray = _core.element_ends(t, states, controls, wheelbase)
    return ends


def disc_acceleration(
    speed: npt.ArrayLike, steer: npt.ArrayLike, a: npt.ArrayLike, omega: npt.ArrayLike, offset: npt.ArrayLike, wheelbase: float
) -> FloatArray:
    """A bound on the acceleration of the point ``offset`` ahead of P while ``|v| <= speed``,
    ``|tan(phi)| <= steer``, ``|a|`` and ``|omega|`` at most the given values (arrays broadcast
    together). With ``u`` the heading's unit vector and ``n`` its normal, the point's acceleration
    is ``(a - d theta'^2) u + (v theta' + d theta'') n``, where ``theta' = v tan(phi) / L`` and
    ``theta'' = (a tan(phi) + v omega sec^2(phi)) / L``."""
    speed, steer, a, omega = (np.asarray(value, dtype=np.float64) for value in (speed, steer, a, omega))
    rate = speed * steer / wheelbase
    turn_acceleration = (a * steer + speed * omega * (1.0 + steer**2)) / wheelbase
    reach = np.abs(offset)
    bound: FloatArray = np.hypot(a + reach * rate**2, speed * rate + reach * turn_acceleration)
    return bound
