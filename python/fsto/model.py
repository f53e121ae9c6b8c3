"""The planning problem as immutable, validated objects: vehicle, obstacle trajectories, scenario.

Every check happens at construction and raises :class:`ScenarioError` (a ``ValueError``) whose
message names the offending field, e.g. ``obstacles[2].radius``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import numpy.typing as npt

from fsto.errors import LARGEST, SMALLEST, InvalidInputError, shown

if TYPE_CHECKING:
    from fsto.geometry import StaticGeometry

FloatArray = npt.NDArray[np.float64]


class ScenarioError(InvalidInputError):
    """A scenario value or document is invalid; ``path`` locates it (``obstacles[2].velocity``),
    ``file`` names the document it was read from, if any."""

    def __init__(self, path: str, message: str, file: str | None = None) -> None:
        located = f"{path}: {message}" if path else message
        super().__init__(f"{file}: {located}" if file else located)
        self.path, self.message, self.file = path, message, file


def _finite(path: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ScenarioError(path, f"must be a number, got {shown(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(path, f"must be within +-{LARGEST:g} (fsto's working range, SI units), got {shown(value)}") from None
    if not math.isfinite(value):
        raise ScenarioError(path, f"must be finite, got {value}")
    if abs(value) > LARGEST:
        raise ScenarioError(path, f"must be within +-{LARGEST:g} (fsto's working range, SI units), got {value:g}")
    return value


def _positive(path: str, value: float) -> float:
    if _finite(path, value) <= 0.0:
        raise ScenarioError(path, f"must be > 0, got {value}")
    if float(value) < SMALLEST:
        raise ScenarioError(path, f"must be at least {SMALLEST:g} (fsto's working range, SI units), got {float(value):g}")
    return float(value)


def _numbers_only(values: object) -> bool:
    """Numbers all the way down: numpy would read "1" and True as 1.0."""
    if isinstance(values, np.ndarray):
        return values.dtype.kind in "iuf" or (values.dtype.kind == "O" and all(_numbers_only(v) for v in values.flat))
    if isinstance(values, (list, tuple)):
        return all(_numbers_only(value) for value in values)
    return isinstance(values, (int, float, np.integer, np.floating)) and not isinstance(values, (bool, np.bool_))


def _array(path: str, values: object, shape_tail: tuple[int, ...] = ()) -> FloatArray:
    if not _numbers_only(values):
        raise ScenarioError(path, "must hold numbers only (no strings, booleans or nulls)")
    try:
        array = np.array(values, dtype=np.float64)
    except OverflowError:
        raise ScenarioError(path, f"must be within +-{LARGEST:g} everywhere (fsto's working range, SI units)") from None
    except (TypeError, ValueError) as err:
        raise ScenarioError(path, f"must be an array of numbers ({shown(str(err), 120)})") from None
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        raise ScenarioError(path, f"must have shape (n, {', '.join(map(str, shape_tail))})".replace(", )", ")"))
    if not np.isfinite(array).all():
        raise ScenarioError(path, "must be finite everywhere")
    if array.size and float(np.abs(array).max()) > LARGEST:
        raise ScenarioError(path, f"must be within +-{LARGEST:g} everywhere (fsto's working range, SI units)")
    array.setflags(write=False)
    return array


# A curve of more control points is better given as several curves or as timed waypoints; beyond
# some 1,000 the binomial weights leave double precision.
MAX_BEZIER_POINTS = 64

# More discs than this buys nothing: with the paper's body, 8 discs are already within 3 % of the
# half width, and each disc adds a collision row per obstacle and node.
MAX_DISCS = 8


@dataclass(frozen=True)
class Vehicle:
    """The car-like AGV of the paper (Fig. 1, Table I). Lengths in m, bounds symmetric.

    ``discs`` chooses the footprint the collision constraints and the verifier use: 1 is the
    paper's covering circle of ``radius`` centred at G; n >= 2 cuts the rectangular body into n
    equal pieces along its axis and covers each with the smallest disc (:meth:`footprint`), a
    much tighter cover. Stage 1 always uses the covering circle: grid nodes carry no heading.
    ``radius`` must cover the body (:meth:`min_covering_radius`, 1.581 m for Table I): a smaller
    circle would let plans succeed while the body's corners overlap obstacles.

    >>> from fsto import Vehicle
    >>> offsets, radius = Vehicle(discs=2).footprint()
    >>> offsets.round(3).tolist(), round(radius, 3)
    ([0.0, 1.414], 1.0)
    """

    wheelbase: float = 1.414
    front_hang: float = 0.707
    rear_hang: float = 0.707
    width: float = 1.414
    radius: float = 2.0
    a_max: float = 1.0
    v_max: float = 1.0
    phi_max: float = 0.35
    omega_max: float = 0.3
    discs: int = 1

    def __post_init__(self) -> None:
        for item in fields(self):
            if item.name != "discs":
                object.__setattr__(self, item.name, _positive(f"vehicle.{item.name}", getattr(self, item.name)))
        if self.phi_max >= math.pi / 2:
            raise ScenarioError("vehicle.phi_max", f"must be < pi/2, got {self.phi_max}")
        discs = self.discs
        if isinstance(discs, bool) or not isinstance(discs, (int, np.integer)) or not 1 <= discs <= MAX_DISCS:
            raise ScenarioError("vehicle.discs", f"must be an integer from 1 to {MAX_DISCS}, got {shown(discs)}")
        object.__setattr__(self, "discs", int(discs))
        least = self.min_covering_radius()
        if self.radius < least * (1.0 - 1e-12):
            raise ScenarioError(
                "vehicle.radius",
                f"{self.radius:g} m does not cover the {self.length:g} m x {self.width:g} m body: the covering circle centred at G "
                f"needs at least {least:.6g} m (for a tighter footprint use vehicle.discs)",
            )

    @property
    def centre_offset(self) -> float:
        """Distance from the rear-axle point P ahead to the geometric centre G."""
        return (self.wheelbase + self.front_hang - self.rear_hang) / 2.0

    def min_covering_radius(self) -> float:
        """Radius of the smallest circle centred at G that covers the rectangular body."""
        return math.hypot(self.length / 2.0, self.width / 2.0)

    @property
    def length(self) -> float:
        return self.rear_hang + self.wheelbase + self.front_hang

    def footprint(self) -> tuple[FloatArray, float]:
        """The collision discs: their centres' offsets ahead of P along the heading, and their
        common radius."""
        if self.discs == 1:
            return np.array([self.centre_offset]), self.radius
        piece = self.length / self.discs
        offsets: FloatArray = -self.rear_hang + piece * (np.arange(self.discs, dtype=np.float64) + 0.5)
        return offsets, math.hypot(piece / 2.0, self.width / 2.0)


def lengths(vectors: FloatArray) -> FloatArray:
    """The length of each planar vector (..., 2): ``np.linalg.norm`` over the last axis, to the
    bit (one product each and their sum), without its overhead per call on a plan's small arrays."""
    x, y = vectors[..., 0], vectors[..., 1]
    length: FloatArray = np.sqrt(x * x + y * y)
    return length


def arrays_equal(a: object, b: object, names: tuple[str, ...]) -> bool:
    """Equality of frozen objects holding numpy arrays, field by field (dataclass ``==`` would
    compare arrays element-wise)."""
    return type(a) is type(b) and all(np.array_equal(getattr(a, n), getattr(b, n)) for n in names)


@dataclass(frozen=True, eq=False)
class Bezier:
    """A Bézier curve of any degree traversed uniformly over ``[0, duration]``, held after.

    >>> from fsto import Bezier
    >>> curve = Bezier([[0, 0], [10, 0], [10, 10]], duration=10.0)
    >>> curve.positions([0.0, 5.0, 10.0, 20.0]).tolist()
    [[0.0, 0.0], [7.5, 2.5], [10.0, 10.0], [10.0, 10.0]]
    >>> curve.speed_bound()
    2.0
    """

    points: FloatArray
    duration: float

    def __post_init__(self) -> None:
        points = _array("bezier", self.points, (2,))
        if len(points) < 2:
            raise ScenarioError("bezier", f"needs at least 2 control points, got {len(points)}")
        if len(points) > MAX_BEZIER_POINTS:
            raise ScenarioError(
                "bezier", f"has {len(points)} control points, more than {MAX_BEZIER_POINTS}: give a long path as timed waypoints"
            )
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "duration", _positive("duration", self.duration))

    def __eq__(self, other: object) -> bool:
        return arrays_equal(self, other, ("points", "duration"))

    __hash__ = None  # type: ignore[assignment]

    def positions(self, t: npt.ArrayLike) -> FloatArray:
        t = np.asarray(t, dtype=np.float64)
        positions: FloatArray = _bezier_product(self.basis(t.reshape(-1)), self.points[None])[0].reshape(*t.shape, 2)
        return positions

    def basis(self, t: npt.ArrayLike) -> FloatArray:
        """The Bernstein basis at times ``t``, shape ``(*t.shape, len(points))``: the same for
        every curve of this degree and duration."""
        s = np.clip(np.asarray(t, dtype=np.float64) / self.duration, 0.0, 1.0)
        # Powers by repeated products: np.power takes several times longer on the 20,000 samples
        # the verifier asks for.
        count = len(self.points)
        rising, falling = np.empty((*s.shape, count)), np.empty((*s.shape, count))
        rising[..., 0] = falling[..., 0] = 1.0
        for i in range(1, count):
            rising[..., i] = rising[..., i - 1] * s
            falling[..., i] = falling[..., i - 1] * (1.0 - s)
        basis: FloatArray = self._binomial * rising * falling[..., ::-1]
        return basis

    @cached_property
    def _binomial(self) -> FloatArray:
        degree = len(self.points) - 1
        return np.array([math.comb(degree, i) for i in range(degree + 1)], dtype=np.float64)

    @cached_property
    def _bounds(self) -> tuple[float, float]:
        speeds, accelerations = _bezier_bounds(self.points[None], self.duration)
        return float(speeds[0]), float(accelerations[0])

    def speed_bound(self) -> float:
        return self._bounds[0]

    def acceleration_bound(self) -> float:
        """A bound on the acceleration between breakpoints."""
        return self._bounds[1]

    def breakpoints(self) -> FloatArray:
        """Where the motion is not smooth: it starts at t = 0 and stops at ``duration``."""
        return np.array([0.0, self.duration])

    def chord_errors(self, starts: npt.ArrayLike, ends: npt.ArrayLike) -> FloatArray:
        """Bounds on the distance from the chord over each interval ``[starts[i], ends[i]]``:
        ``|accel| step^2 / 8`` within ``[0, duration]``, nothing where the curve holds still, and
        on an interval across a breakpoint, where the velocity jumps, ``speed step / 2``."""
        return _chord_errors(self, starts, ends, self._bounds[1])


@dataclass(frozen=True, eq=False)
class Waypoints:
    """Timed waypoints, linear in between, holding the first and last positions outside."""

    t: FloatArray
    x: FloatArray
    y: FloatArray
    key: ClassVar[str] = "waypoints"

    def __post_init__(self) -> None:
        for name in ("t", "x", "y"):
            object.__setattr__(self, name, _array(f"{self.key}.{name}", getattr(self, name)))
        if not len(self.t) == len(self.x) == len(self.y) or len(self.t) == 0:
            raise ScenarioError(self.key, "t, x and y must be non-empty and of equal length")
        steps = np.diff(self.t)
        if (steps <= 0).any():
            bad = int(np.argmax(steps <= 0)) + 1
            raise ScenarioError(f"{self.key}.t", f"must be increasing, but t[{bad}] = {self.t[bad]} follows {self.t[bad - 1]}")
        with np.errstate(over="ignore", divide="ignore"):
            speeds = np.hypot(np.diff(self.x), np.diff(self.y)) / steps
        if not np.isfinite(speeds).all():
            bad = int(np.argmax(~np.isfinite(speeds))) + 1
            raise ScenarioError(
                f"{self.key}.t", f"t[{bad}] = {self.t[bad]} is too close to t[{bad - 1}] for the move between them: the speed overflows"
            )

    def __eq__(self, other: object) -> bool:
        return arrays_equal(self, other, ("t", "x", "y"))

    __hash__ = None  # type: ignore[assignment]

    def positions(self, t: npt.ArrayLike) -> FloatArray:
        t = np.asarray(t, dtype=np.float64)
        return np.stack([np.interp(t, self.t, self.x), np.interp(t, self.t, self.y)], axis=-1)

    def speed_bound(self) -> float:
        return self._speed_bound

    @cached_property
    def _speed_bound(self) -> float:
        if len(self.t) < 2:
            return 0.0
        return float((np.hypot(np.diff(self.x), np.diff(self.y)) / np.diff(self.t)).max())

    def acceleration_bound(self) -> float:
        return 0.0

    def breakpoints(self) -> FloatArray:
        """The waypoint times, where the velocity changes."""
        return self.t

    def chord_errors(self, starts: npt.ArrayLike, ends: npt.ArrayLike) -> FloatArray:
        """Nothing on an interval between two waypoint times, ``speed step / 2`` across one."""
        return _chord_errors(self, starts, ends, 0.0)


@dataclass(frozen=True, eq=False)
class Samples(Waypoints):
    """Densely sampled positions given by the user, linear between samples."""

    key: ClassVar[str] = "samples"


@dataclass(frozen=True)
class ConstantVelocity:
    position: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("position", "velocity"):
            values = _array(name, [getattr(self, name)], (2,))[0]
            object.__setattr__(self, name, (float(values[0]), float(values[1])))

    def positions(self, t: npt.ArrayLike) -> FloatArray:
        times: FloatArray = np.asarray(t, dtype=np.float64)[..., None]
        return np.asarray(self.position, dtype=np.float64) + times * np.asarray(self.velocity, dtype=np.float64)

    def speed_bound(self) -> float:
        return math.hypot(*self.velocity)

    def acceleration_bound(self) -> float:
        return 0.0

    def breakpoints(self) -> FloatArray:
        return np.empty(0)

    def chord_errors(self, starts: npt.ArrayLike, ends: npt.ArrayLike) -> FloatArray:
        return np.zeros(np.broadcast(np.asarray(starts), np.asarray(ends)).shape)


@dataclass(frozen=True)
class Shifted:
    """Another trajectory seen from a clock started ``start`` seconds later, plus a ``drift``
    (m/s) times the time on that clock: what a planner started at ``start`` is told when its
    predictions err by a constant velocity. No file form: save the original scenario instead.

    >>> from fsto import ConstantVelocity, Shifted
    >>> Shifted(ConstantVelocity((0, 0), (1, 0)), start=2.0, drift=(0, 0.5)).positions([0.0, 2.0]).tolist()
    [[2.0, 0.0], [4.0, 1.0]]
    """

    base: Trajectory
    start: float
    drift: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _finite("start", self.start))
        values = _array("drift", [self.drift], (2,))[0]
        object.__setattr__(self, "drift", (float(values[0]), float(values[1])))

    def positions(self, t: npt.ArrayLike) -> FloatArray:
        times = np.asarray(t, dtype=np.float64)
        positions: FloatArray = self.base.positions(times + self.start) + times[..., None] * np.asarray(self.drift)
        return positions

    def speed_bound(self) -> float:
        return self.base.speed_bound() + math.hypot(*self.drift)

    def acceleration_bound(self) -> float:
        return self.base.acceleration_bound()

    def breakpoints(self) -> FloatArray:
        breakpoints: FloatArray = self.base.breakpoints() - self.start
        return breakpoints

    def chord_errors(self, starts: npt.ArrayLike, ends: npt.ArrayLike) -> FloatArray:
        # A linear drift moves every chord with the path: the base's bound stands.
        return self.base.chord_errors(np.asarray(starts) + self.start, np.asarray(ends) + self.start)


Trajectory = Bezier | Waypoints | ConstantVelocity | Shifted


def _chord_errors(trajectory: Bezier | Waypoints, starts: npt.ArrayLike, ends: npt.ArrayLike, acceleration: float) -> FloatArray:
    """For a motion smooth between its breakpoints, with ``|accel| <= acceleration`` there and at
    rest before the first and after the last: bounds on its distance from the chord over each
    interval. Within a smooth stretch the chord error is at most ``accel step^2 / 8``; across a
    breakpoint only the speed bounds it, by ``speed step / 2`` (a path of speed at most V stays
    within ``2 V s (step - s) / step`` of its chord)."""
    starts, ends = np.asarray(starts, dtype=np.float64), np.asarray(ends, dtype=np.float64)
    breakpoints = trajectory.breakpoints()
    step = ends - starts
    errors: FloatArray = acceleration / 8.0 * step * step
    first, last = float(starts.min(initial=np.inf)), float(ends.max(initial=-np.inf))
    if first >= breakpoints[0] and last <= breakpoints[-1] and len(breakpoints) <= 2:
        return errors  # within the one smooth stretch (the common case: a Bézier over the horizon)
    errors[(ends <= breakpoints[0]) | (starts >= breakpoints[-1])] = 0.0
    # The intervals with a breakpoint strictly inside: none, where every breakpoint is a sample.
    inside = breakpoints[(breakpoints > first) & (breakpoints < last)]
    if len(inside):
        across = np.searchsorted(inside, ends, side="left") > np.searchsorted(inside, starts, side="right")
        errors[across] = trajectory.speed_bound() * step[across] / 2.0
    return errors


def _bezier_bounds(points: FloatArray, duration: float) -> tuple[FloatArray, FloatArray]:
    """Bounds on the speed and on the acceleration of Bézier curves of one degree and duration
    (control points (curves, count, 2)): the hodograph and the second derivative are Béziers of the
    scaled differences, whose convex hulls bound them."""
    degree = points.shape[1] - 1
    speeds: FloatArray = degree * lengths(np.diff(points, axis=1)).max(axis=1) / duration
    second = lengths(np.diff(points, n=2, axis=1)).max(axis=1) if degree >= 2 else np.zeros(len(points))
    accelerations: FloatArray = degree * (degree - 1) * second / duration**2
    return speeds, accelerations


def _bezier_product(basis: FloatArray, points: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """The positions (curves, samples, 2) of Bézier curves of one degree from their basis (samples,
    count) and control points (curves, count, 2), into ``out`` if given. Every Bézier position is
    computed by this one product, so that curves evaluated together are, bit for bit, each curve
    evaluated alone."""
    product: FloatArray = np.matmul(basis[None], points, out=out)
    return product


def _bezier_form(trajectory: Trajectory) -> tuple[Bezier, float, tuple[float, float]] | None:
    """The Bézier curve, clock shift and drift that make up ``trajectory``, when it is one."""
    if isinstance(trajectory, Bezier):
        return trajectory, 0.0, (0.0, 0.0)
    if isinstance(trajectory, Shifted) and isinstance(trajectory.base, Bezier):
        return trajectory.base, trajectory.start, trajectory.drift
    return None


@dataclass(frozen=True)
class Obstacle:
    radius: float
    trajectory: Trajectory

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive("radius", self.radius))
        if not isinstance(self.trajectory, (Bezier, Waypoints, ConstantVelocity, Shifted)):
            raise ScenarioError(
                "trajectory", f"must be a Bezier, Waypoints, Samples, ConstantVelocity or Shifted, got {shown(self.trajectory)}"
            )


@dataclass(frozen=True)
class State:
    """Configuration [x, y, theta, v, phi, a, omega] of eq. (3); the goal uses the same fields."""

    x: float
    y: float
    theta: float = 0.0
    v: float = 0.0
    phi: float = 0.0
    a: float = 0.0
    omega: float = 0.0

    def __post_init__(self) -> None:
        for item in fields(self):
            object.__setattr__(self, item.name, _finite(item.name, getattr(self, item.name)))

    def centre(self, offset: float) -> tuple[float, float]:
        """Where the body's centre G is, ``offset`` (``Vehicle.centre_offset``) ahead of P."""
        return self.x + offset * math.cos(self.theta), self.y + offset * math.sin(self.theta)


@dataclass(frozen=True)
class MapBounds:
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        for item in fields(self):
            object.__setattr__(self, item.name, _finite(f"map.{item.name}", getattr(self, item.name)))
        for axis in ("x", "y"):
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if hi <= lo:
                raise ScenarioError(f"map.{axis}_max", f"must exceed {axis}_min = {lo}, got {hi}")

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


def _no_static_geometry() -> StaticGeometry:
    from fsto.geometry import StaticGeometry

    return StaticGeometry()


@dataclass(frozen=True, eq=False)
class _BezierGroup:
    """Bézier obstacles that share one basis: the first one's ``curve`` (degree, duration), the
    clock ``start``, the obstacles' indices ``members`` (a slice where they are consecutive, so
    that their positions are written in place), their control points ``points`` (members, count,
    2) and their ``drifts`` (members, 2), None when all are zero."""

    curve: Bezier
    start: float
    members: slice | npt.NDArray[np.intp]
    points: FloatArray
    drifts: FloatArray | None


@dataclass(frozen=True)
class Scenario:
    """One planning problem: map, horizon t_f, vehicle, start (eq. 3), goal (eqs. 4-5), obstacles,
    and the static geometry (:class:`fsto.StaticGeometry`: walls, shelves, occupancy-grid maps)."""

    map: MapBounds
    horizon: float
    start: State
    goal: State
    obstacles: tuple[Obstacle, ...] = ()
    vehicle: Vehicle = field(default_factory=Vehicle)
    static: StaticGeometry = field(default_factory=_no_static_geometry)

    def __post_init__(self) -> None:
        from fsto.geometry import StaticGeometry

        for name, kind in (("map", MapBounds), ("start", State), ("goal", State), ("vehicle", Vehicle), ("static", StaticGeometry)):
            if not isinstance(getattr(self, name), kind):
                raise ScenarioError(name, f"must be an fsto.{kind.__name__}, got {shown(getattr(self, name))}")
        object.__setattr__(self, "horizon", _positive("horizon", self.horizon))
        try:
            object.__setattr__(self, "obstacles", tuple(self.obstacles))
        except TypeError:
            raise ScenarioError("obstacles", f"must be a sequence of fsto.Obstacle, got {shown(self.obstacles)}") from None
        for index, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, Obstacle):
                raise ScenarioError(f"obstacles[{index}]", f"must be an fsto.Obstacle, got {shown(obstacle)}")
        # The body's centre G is what stays in the map (Stage 1 searches it, Stage 2 keeps it in);
        # P may stick out behind it, as it does at the paper's start.
        gx, gy = self.start.centre(self.vehicle.centre_offset)
        if not self.map.contains(gx, gy):
            radians = "" if abs(self.start.theta) <= 2 * math.pi else f" (theta {self.start.theta:g} is in radians)"
            raise ScenarioError(
                "start",
                f"the body's centre ({gx:.6g}, {gy:.6g}) of the start ({self.start.x}, {self.start.y}, the rear axle) lies "
                f"outside the map {self.map}{radians}",
            )
        limits = {"v": self.vehicle.v_max, "phi": self.vehicle.phi_max, "a": self.vehicle.a_max, "omega": self.vehicle.omega_max}
        for name, bound in limits.items():
            for role, state in (("start", self.start), ("goal", self.goal)):
                value = getattr(state, name)
                if abs(value) > bound:
                    raise ScenarioError(f"{role}.{name}", f"|{value}| exceeds the vehicle bound {bound}")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Scenario:
        from fsto.scenario_file import load

        return load(path)

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
        """Writes the fsto.scenario/2 file atomically; ``overwrite=False`` keeps an existing file."""
        from fsto.scenario_file import save

        save(self, path, overwrite=overwrite)

    def obstacle_radii(self) -> FloatArray:
        """Each obstacle's radius, (obstacles,), read-only."""
        return self._radii

    @cached_property
    def _radii(self) -> FloatArray:
        radii = np.array([obstacle.radius for obstacle in self.obstacles], dtype=np.float64)
        radii.setflags(write=False)
        return radii

    def obstacle_speed_bounds(self) -> FloatArray:
        """Each obstacle's bound on its speed (its trajectory's ``speed_bound()``), (obstacles,)."""
        return self._motion_bounds[0]

    def obstacle_acceleration_bounds(self) -> FloatArray:
        """Each obstacle's bound on its acceleration between breakpoints (its trajectory's
        ``acceleration_bound()``), (obstacles,)."""
        return self._motion_bounds[1]

    def obstacle_chord_errors(self, starts: npt.ArrayLike, ends: npt.ArrayLike) -> FloatArray:
        """Each obstacle's ``chord_errors`` over the intervals ``[starts[i], ends[i]]``, shape
        (obstacles, intervals): the Béziers whose one smooth stretch holds every interval, the
        common case, in one product, by the same arithmetic as their own."""
        starts, ends = np.asarray(starts, dtype=np.float64), np.asarray(ends, dtype=np.float64)
        step = ends - starts
        first, last = float(starts.min(initial=np.inf)), float(ends.max(initial=-np.inf))
        smooth = np.array(
            [isinstance(o.trajectory, Bezier) and first >= 0.0 and last <= o.trajectory.duration for o in self.obstacles], dtype=bool
        )
        errors = np.empty((len(self.obstacles), len(step)))
        errors[smooth] = self.obstacle_acceleration_bounds()[smooth, None] / 8.0 * step * step
        for index in np.flatnonzero(~smooth):
            errors[index] = self.obstacles[index].trajectory.chord_errors(starts, ends)
        return errors

    @cached_property
    def _motion_bounds(self) -> tuple[FloatArray, FloatArray]:
        """The speed and acceleration bounds, the Bézier obstacles of a group in one array
        operation each, by the same arithmetic as :class:`Bezier`'s and :class:`Shifted`'s own,
        instead of several numpy calls per obstacle."""
        count = len(self.obstacles)
        speeds, accelerations = np.empty(count), np.empty(count)
        groups, others = self._bezier_groups
        for index in others:
            trajectory = self.obstacles[index].trajectory
            speeds[index], accelerations[index] = trajectory.speed_bound(), trajectory.acceleration_bound()
        for group in groups:
            speed, acceleration = _bezier_bounds(group.points, group.curve.duration)
            if group.drifts is not None:
                speed = speed + np.array([math.hypot(*drift) for drift in group.drifts])
            speeds[group.members], accelerations[group.members] = speed, acceleration
        speeds.setflags(write=False)
        accelerations.setflags(write=False)
        return speeds, accelerations

    def obstacle_positions(self, t: npt.ArrayLike) -> FloatArray:
        """Positions of every obstacle at times ``t``: shape (obstacles, len(t), 2). Bézier
        obstacles of one degree and duration, seen from one clock, share the basis and are
        evaluated by one matrix product."""
        t = np.asarray(t, dtype=np.float64)
        positions = np.empty((len(self.obstacles), *t.shape, 2))
        groups, others = self._bezier_groups
        for index in others:
            positions[index] = self.obstacles[index].trajectory.positions(t)
        flat = t.reshape(-1)
        for group in groups:
            # (samples, count) @ (members, count, 2): every member in one product.
            basis = group.curve.basis(flat + group.start)
            count = len(group.points)
            consecutive = isinstance(group.members, slice)
            block = positions[group.members].reshape(count, len(flat), 2) if consecutive else None
            block = _bezier_product(basis, group.points, block)
            if group.drifts is not None:
                block += flat[None, :, None] * group.drifts[:, None, :]
            if not consecutive:
                positions[group.members] = block.reshape(count, *t.shape, 2)
        return positions

    @cached_property
    def _bezier_groups(self) -> tuple[list[_BezierGroup], list[int]]:
        """The obstacles that are Bézier curves, grouped by degree, duration and clock shift, and
        the indices of the others."""
        members: dict[tuple[int, float, float], list[tuple[int, Bezier, tuple[float, float]]]] = {}
        others = []
        for index, obstacle in enumerate(self.obstacles):
            form = _bezier_form(obstacle.trajectory)
            if form is None:
                others.append(index)
                continue
            curve, start, drift = form
            members.setdefault((len(curve.points), curve.duration, start), []).append((index, curve, drift))
        groups = []
        for (_, _, start), group in members.items():
            points = np.stack([curve.points for _, curve, _ in group])
            drifts = np.array([drift for _, _, drift in group], dtype=np.float64)
            indices = [index for index, _, _ in group]
            consecutive = indices == list(range(indices[0], indices[0] + len(indices)))
            span = slice(indices[0], indices[0] + len(indices)) if consecutive else np.array(indices)
            groups.append(_BezierGroup(group[0][1], start, span, points, drifts if drifts.any() else None))
        return groups, others
