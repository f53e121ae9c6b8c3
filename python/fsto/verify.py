"""An independent check of a trajectory against a scenario, with numpy and the core's motion.

It shares no code with the optimal control problem. The motion it checks is the one the vehicle
makes: the kinematic bicycle integrated from the scenario's start with the returned controls held
over each element (:mod:`fsto.motion`). It requires that

- each element's motion from its returned node reaches the next node (``dynamics``), and the
  motion from the start stays close to every node (``drift``);
- the bounds (1b)-(1e) and the boundary conditions (3)-(4) hold at the nodes (the motion's speed
  and steering, linear within each element, meet the nodes' to the ``dynamics`` tolerance);
- every footprint disc stays clear of every obstacle at every instant (``collision``), the body's
  centre G stays in the map (``map``), and with terminal safety the vehicle braking after t_f
  stays clear too (``terminal safety``).

The clearance is certified between samples, not estimated. Samples fall on every node and every
instant where an obstacle's motion is not smooth (a Bézier's start and ``duration``, waypoint and
sample times). Over an interval of length ``tau`` between samples, a motion whose acceleration is
at most ``A`` stays within ``A tau^2 / 8`` of its chord. A footprint disc's ``A`` comes from the
interval's extreme speed and steering, both linear in time
(:func:`fsto.motion.disc_acceleration`); an obstacle's bound is its own
(:meth:`fsto.Bezier.chord_errors`). The offset between disc centre and obstacle centre therefore
stays within the sum of both bounds of its chord, whose distance from the origin is computed
exactly. ``certified_clearance`` is that distance less the bounds and the radii, minimized over
intervals, discs and obstacles: a lower bound on the true least clearance. What it assumes: the
obstacles follow their given trajectories, and the quadrature of :mod:`fsto.motion` is exact
(its error is about 1e-10 m per interval).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import cast

import numpy as np
import numpy.typing as npt

from fsto.errors import is_count, is_number, require, shown
from fsto.geometry import frame_distance
from fsto.model import FloatArray, Scenario
from fsto.motion import disc_acceleration, element_ends, replay, sample_times


@dataclass(frozen=True)
class Tolerances:
    """What the verifier allows. ``dynamics`` (m, and m/s and rad for v and phi): how far each
    element's motion from its node may end from the next node; ``heading`` (rad) the same for
    the heading. ``drift`` (m): how far the motion from the start may pass from any node.
    ``bounds`` and ``boundary``: violations of the bounds and of the boundary conditions.
    ``clearance`` (m): how far inside an obstacle the certified clearance may go (0: not at all).

    ``first_step`` (s) is the spacing of the clearance samples, and ``sample_step`` (s) the finer
    spacing of a second certificate for a plan the first does not clear (``map``, ``collision`` or
    ``static collision``); both are widened where the horizon would need more than
    ``max_samples``. The certified clearance is a lower bound at any spacing, only looser (by up
    to about ``A step^2 / 4`` for accelerations up to ``A``): a pass at the first spacing is a
    proof, and a clearance it cannot prove gets the tighter bound; an hour-long horizon then
    costs milliseconds instead of 180,000 samples."""

    dynamics: float = 1e-4
    heading: float = 1e-5
    drift: float = 0.01
    bounds: float = 1e-7
    boundary: float = 1e-6
    clearance: float = 0.0
    first_step: float = 0.1
    sample_step: float = 0.02
    max_samples: int = 20_000

    def __post_init__(self) -> None:
        for name in ("dynamics", "heading", "drift", "bounds", "boundary", "clearance"):
            value = getattr(self, name)
            require(is_number(value) and value >= 0, f"Tolerances.{name}", f"must be a finite number >= 0, got {shown(value)}")
        for name in ("first_step", "sample_step"):
            value = getattr(self, name)
            require(is_number(value) and value > 0, f"Tolerances.{name}", f"must be a finite number > 0, got {shown(value)}")
        require(is_count(self.max_samples, 1), "Tolerances.max_samples", f"must be an integer >= 1, got {shown(self.max_samples)}")


@dataclass(frozen=True)
class Verification:
    """Worst violation of each requirement (0 when met) and the clearance figures, in SI units.

    ``dynamics_residual`` and ``heading_residual``: how far the motion of an element from its
    node ends from the next node (m, or m/s and rad for v and phi; rad), the first also how far
    the motion's v and phi pass the nodes'. ``drift``: how far the
    motion from the start passes from a node (m). ``min_clearance`` is the least sampled
    clearance of that motion (at ``min_clearance_time``), ``certified_clearance`` a lower bound on
    its true least clearance at every instant, ``node_clearance`` the least clearance of the
    returned states at the nodes alone: the paper's feasibility test, reported for comparison and
    not used to pass.

    ``static_clearance`` is the certified least clearance from the static geometry (the pieces of
    :meth:`fsto.StaticGeometry.pieces`), ``static_clearance_piece`` the piece it is nearest to.

    Figures that do not exist are ``None``: clearances without obstacles or static geometry,
    everything when the trajectory holds a NaN or an infinity.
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
    heading_residual: float | None = None
    drift: float | None = None
    static_clearance: float | None = None
    static_clearance_piece: int | None = None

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
    if not (np.isfinite(states).all() and np.isfinite(controls).all() and np.isfinite(t).all()):
        return Verification(False, ("not finite",))
    failures: list[str] = []
    if (np.diff(t) <= 0).any() or abs(t[0]) > 1e-12 or abs(t[-1] - scenario.horizon) > 1e-9 * max(1.0, scenario.horizon):
        return Verification(False, ("time grid",))

    wheelbase = vehicle.wheelbase
    ends = element_ends(t, states, controls, wheelbase)
    residual = np.abs(ends - states[1:])
    dynamics = float(max(np.hypot(residual[:, 0], residual[:, 1]).max(), residual[:, 3:].max()))
    heading = float(residual[:, 2].max())
    if dynamics > tolerances.dynamics or heading > tolerances.heading:
        failures.append("dynamics")

    initial = np.array([start.x, start.y, start.theta, start.v, start.phi])
    breakpoints = _breakpoints(scenario)
    # A certificate is a lower bound at any spacing: one at the first spacing that holds is a
    # proof, and only a plan it does not clear is sampled again at the fine spacing.
    sampled = _sampled(scenario, t, controls, initial, breakpoints, tolerances.first_step, require_in_map, tolerances)
    if sampled.failures and tolerances.first_step > tolerances.sample_step:
        sampled = _sampled(scenario, t, controls, initial, breakpoints, tolerances.sample_step, require_in_map, tolerances)
    times, motion = sampled.times, sampled.motion
    at_nodes = np.searchsorted(times, t)
    # The motion's v and phi are sums of the controls: they must meet the nodes' as each element does.
    offset = motion[at_nodes] - states
    dynamics = max(dynamics, float(np.abs(offset[:, 3:]).max()))
    if dynamics > tolerances.dynamics and "dynamics" not in failures:
        failures.append("dynamics")
    drift = float(np.hypot(offset[:, 0], offset[:, 1]).max())
    if drift > tolerances.drift:
        failures.append("drift")

    # v and phi are linear within an element: their bounds hold wherever they hold at the nodes.
    excess = [
        np.abs(states[:, 3]) - vehicle.v_max,
        np.abs(states[:, 4]) - vehicle.phi_max,
        np.abs(controls[:, 0]) - vehicle.a_max,
        np.abs(controls[:, 1]) - vehicle.omega_max,
    ]
    bound = max(0.0, max(float(e.max()) for e in excess))
    if bound > tolerances.bounds:
        failures.append("bounds")

    first = np.concatenate([states[0] - initial, [controls[0, 0] - start.a, controls[0, 1] - start.omega]])
    last = np.array([states[-1, 3] - goal.v, states[-1, 4] - goal.phi])
    boundary = float(np.abs(np.concatenate([first, last])).max())
    if boundary > tolerances.boundary:
        failures.append("boundary conditions")
    failures += sampled.failures

    node_clearance = None
    if sampled.positions is not None:
        offsets, radius = vehicle.footprint()
        at = sampled.positions[:, at_nodes]
        obstacle_radii = scenario.obstacle_radii()[:, None]
        node_clearance = min(
            float((np.hypot(gx_ - at[..., 0], gy_ - at[..., 1]) - radius - obstacle_radii).min())
            for gx_, gy_ in (_disc_centre(states, offset) for offset in offsets)
        )
    braking = (scenario.obstacles or scenario.static) and terminal_safety > 0
    if braking and braking_clearance(scenario, motion[-1], terminal_safety, tolerances.sample_step) < -tolerances.clearance:
        failures.append("terminal safety")
    return Verification(
        not failures,
        tuple(failures),
        dynamics,
        bound,
        boundary,
        sampled.map_violation,
        *sampled.clearance,
        node_clearance=node_clearance,
        samples=len(times),
        heading_residual=heading,
        drift=drift,
        static_clearance=sampled.walls[0],
        static_clearance_piece=sampled.walls[1],
    )


def _breakpoints(scenario: Scenario) -> FloatArray:
    """Every instant where an obstacle's motion is not smooth."""
    return np.concatenate([np.empty(0), *(o.trajectory.breakpoints() for o in scenario.obstacles)])


@dataclass(frozen=True)
class _Sampled:
    """The motion and the obstacles' positions (None without obstacles) at the clearance samples,
    and what they certify: the map violation, the footprint clearance figures (sampled, its time
    and obstacle, certified), the static clearance and its piece, and the requirements among
    ``map``, ``collision`` and ``static collision`` they fail."""

    times: FloatArray
    motion: FloatArray
    positions: FloatArray | None
    map_violation: float
    clearance: tuple[float | None, float | None, int | None, float | None]
    walls: tuple[float | None, int | None]
    failures: list[str]


def _sampled(
    scenario: Scenario,
    t: FloatArray,
    controls: FloatArray,
    initial: FloatArray,
    breakpoints: FloatArray,
    step: float,
    require_in_map: bool,
    tolerances: Tolerances,
) -> _Sampled:
    """The motion from ``initial`` sampled at most ``step`` apart (wider where the horizon would
    need more than ``tolerances.max_samples``), with the obstacles' breakpoints among the samples
    where they fit, and the clearances certified on those samples."""
    vehicle = scenario.vehicle
    step = max(step, (t[-1] - t[0]) / max(1, tolerances.max_samples))
    breakpoints_sampled = len(breakpoints) <= tolerances.max_samples
    times = sample_times(t, step, breakpoints if breakpoints_sampled else None)
    motion = replay(t, initial, controls, vehicle.wheelbase, times)
    failures: list[str] = []
    element = np.clip(np.searchsorted(t, times[:-1], side="right") - 1, 0, len(t) - 2)
    held, steps = controls[element], np.diff(times)
    # The footprint discs' bows, and G's for the map.
    every = disc_bows(scenario, motion, held, steps, np.append(vehicle.footprint()[0], vehicle.centre_offset))
    bows, centre_bow = every[:-1], every[-1]
    bounds = scenario.map
    gx, gy = _disc_centre(motion, vehicle.centre_offset)
    edges = np.stack([bounds.x_min - gx, gx - bounds.x_max, bounds.y_min - gy, gy - bounds.y_max])
    map_violation = max(0.0, _beyond(edges, centre_bow))
    if require_in_map and map_violation > tolerances.bounds:
        failures.append("map")
    clearance: tuple[float | None, float | None, int | None, float | None] = (None, None, None, None)
    positions = scenario.obstacle_positions(times) if scenario.obstacles else None
    if positions is not None:
        clearance = footprint_clearance(scenario, times, motion, bows, positions, breakpoints_sampled)
        if clearance[3] < -tolerances.clearance:
            failures.append("collision")
    walls: tuple[float | None, int | None] = (None, None)
    if scenario.static:
        walls = static_clearance(scenario, motion, bows)
        if walls[0] < -tolerances.clearance:
            failures.append("static collision")
    return _Sampled(times, motion, positions, map_violation, clearance, walls, failures)


def disc_bows(
    scenario: Scenario, states: FloatArray, controls: FloatArray, steps: FloatArray, offsets: FloatArray | None = None
) -> FloatArray:
    """For each footprint disc (or each of ``offsets`` ahead of P) and each interval between the
    samples ``states`` (samples, 5), ``steps`` long under ``controls`` (intervals, 2): how far the
    disc centre can stray from its chord, ``|c''| steps^2 / 8``, with ``|c''|`` bounded from the
    interval's extreme speed and steering. Shape (discs, intervals)."""
    vehicle = scenario.vehicle
    if offsets is None:
        offsets = vehicle.footprint()[0]
    speed = np.maximum(np.abs(states[:-1, 3]), np.abs(states[1:, 3]))
    steer = np.maximum(np.abs(np.tan(states[:-1, 4])), np.abs(np.tan(states[1:, 4])))
    acceleration = disc_acceleration(speed, steer, np.abs(controls[:, 0]), np.abs(controls[:, 1]), offsets[:, None], vehicle.wheelbase)
    bows: FloatArray = acceleration * steps**2 / 8.0
    return bows


# The most samples of the braking motion after t_f: a long window gets a wider step, which the
# certificate's bows account for, instead of unbounded memory.
BRAKING_SAMPLES = 20_000


def braking_states(scenario: Scenario, final: FloatArray, duration: float, step: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The vehicle after t_f: from state ``final`` it brakes at ``a_max`` to a stop with the
    steering held, integrated exactly on the arc. Returns times after t_f (every ``step`` at most
    over ``duration``, widened to at most ``BRAKING_SAMPLES`` samples, the stop included), the
    states (samples, 5) there, and the controls (intervals, 2) between them."""
    vehicle = scenario.vehicle
    x0, y0, theta0, v0, phi = (float(value) for value in final)
    stop = abs(v0) / vehicle.a_max
    after = np.linspace(0.0, duration, min(BRAKING_SAMPLES, max(2, math.ceil(duration / step) + 1)))
    if 0.0 < stop < duration:
        after = np.union1d(after, [stop])
    moving = np.minimum(after, stop)
    speed = np.sign(v0) * np.maximum(0.0, abs(v0) - vehicle.a_max * after)
    travelled = np.sign(v0) * (abs(v0) * moving - vehicle.a_max * moving**2 / 2.0)
    turn = np.tan(phi) / vehicle.wheelbase * travelled
    theta = theta0 + turn
    # The chord of an arc of length s turning by d: s sinc(d / 2) along the mean heading, which
    # stays exact as the curvature goes to 0 (numpy's sinc is sin(pi x) / (pi x)).
    chord = travelled * np.sinc(turn / (2 * np.pi))
    x, y = x0 + chord * np.cos(theta0 + turn / 2), y0 + chord * np.sin(theta0 + turn / 2)
    braking = np.where(after[:-1] < stop, -np.sign(v0) * vehicle.a_max, 0.0)
    controls = np.column_stack([braking, np.zeros_like(braking)])
    return after, np.column_stack([x, y, theta, speed, np.full_like(after, phi)]), controls


def braking_clearance(scenario: Scenario, final: FloatArray, duration: float, step: float) -> float:
    """Certified least clearance from the obstacles and the static geometry of the vehicle braking
    from state ``final`` at t_f (:func:`braking_states`) over the next ``duration`` seconds."""
    after, braking, controls = braking_states(scenario, final, duration, step)
    times = scenario.horizon + after
    bows = disc_bows(scenario, braking, controls, np.diff(after))
    return _clearance(scenario, times, braking, bows, False)


def _clearance(scenario: Scenario, times: FloatArray, states: FloatArray, bows: FloatArray, breakpoints_sampled: bool) -> float:
    """The certified least clearance from the obstacles and the static geometry alike."""
    least = math.inf
    if scenario.obstacles:
        least = footprint_clearance(scenario, times, states, bows, scenario.obstacle_positions(times), breakpoints_sampled)[3]
    if scenario.static:
        least = min(least, static_clearance(scenario, states, bows)[0])
    return least


def certified_clearance(
    scenario: Scenario, t: FloatArray, start: FloatArray, controls: FloatArray, tolerances: Tolerances = Tolerances()
) -> float:
    """The certified least clearance from the obstacles and the static geometry of the motion from
    ``start`` (x, y, theta, v, phi) under ``controls`` held over the elements of ``t``: what
    :func:`verify` requires of a plan, at its finer spacing ``tolerances.sample_step``."""
    sampled = _sampled(scenario, t, controls, start, _breakpoints(scenario), tolerances.sample_step, False, tolerances)
    obstacles, walls = sampled.clearance[3], sampled.walls[0]
    return min(math.inf if obstacles is None else obstacles, math.inf if walls is None else walls)


# Intervals per block of the clearance's screening, and the size (obstacles x samples) up to which
# screening costs more than it saves: every sample is then evaluated at once.
SCREEN_BLOCK = 64
SCREEN_FROM = 50_000


def footprint_clearance(
    scenario: Scenario, times: FloatArray, states: FloatArray, bows: FloatArray, positions: FloatArray, breakpoints_sampled: bool = False
) -> tuple[float, float, int, float]:
    """Clearance of the vehicle's footprint along the sampled ``states`` at ``times`` from the
    obstacles at ``positions`` (obstacles, samples, 2), each disc within its ``bows`` (discs,
    intervals) of its chord between samples: the least sampled clearance, its time and obstacle,
    and the certified lower bound on the least clearance at every instant (see the module). With
    ``breakpoints_sampled``, every obstacle's breakpoints are among ``times``, so that each moves
    smoothly between samples.

    Most obstacles are far from the vehicle most of the time, so the samples are screened in
    blocks of ``SCREEN_BLOCK`` intervals first: within a block, the disc and the obstacle stay
    within a circle about their positions at the block's middle (the disc's from its samples, the
    obstacle's from its speed bound), which bounds from below every figure of the block. Blocks are
    then evaluated sample by sample in the order of their bounds, until no bound left is below the
    least sampled clearance found: the figures are those of evaluating every sample. Small
    problems (``SCREEN_FROM``) skip the screening."""
    offsets, radius = scenario.vehicle.footprint()
    radii = scenario.obstacle_radii() + radius
    steps = np.diff(times)
    intervals = len(steps)
    speeds = scenario.obstacle_speed_bounds()
    squares = steps**2 / 8.0
    accelerations = scenario.obstacle_acceleration_bounds() if breakpoints_sampled else None
    chord_errors = None if breakpoints_sampled else scenario.obstacle_chord_errors(times[:-1], times[1:])

    def obstacle_bows(rows: npt.NDArray[np.intp], spans: npt.NDArray[np.intp]) -> FloatArray:
        """How far obstacles ``rows`` stray from their chords over intervals ``spans`` (broadcast)."""
        if accelerations is None:
            assert chord_errors is not None
            errors: FloatArray = chord_errors[rows, spans]
            return errors
        bows: FloatArray = accelerations[rows] * squares[spans]
        return bows

    def obstacle_travel(rows: npt.NDArray[np.intp], spans: npt.NDArray[np.intp]) -> FloatArray:
        """How far obstacles ``rows`` can move over intervals ``spans`` (broadcast)."""
        travel: FloatArray = speeds[rows] * steps[spans]
        return travel

    least = _Least()
    screened = len(radii) * len(times) > SCREEN_FROM
    if screened:
        # Block b holds the intervals [b B, (b + 1) B) and their samples; indices past the end
        # repeat the last sample, a zero-length interval that lowers no figure.
        first = np.arange(0, intervals, SCREEN_BLOCK)
        block_samples = np.minimum(first[:, None] + np.arange(SCREEN_BLOCK + 1)[None, :], intervals)
        block_intervals = np.minimum(first[:, None] + np.arange(SCREEN_BLOCK)[None, :], intervals - 1)
        middle = block_samples[:, SCREEN_BLOCK // 2]
        reach = np.abs(times[block_samples] - times[middle][:, None]).max(axis=1)
        # A block's largest bow: with acceleration bounds, the obstacle's bound times the block's
        # longest interval (the product rounds monotonically in the interval).
        if accelerations is not None:
            block_bows = accelerations[:, None] * np.maximum.reduceat(squares, first)[None, :]
        else:
            assert chord_errors is not None
            block_bows = np.maximum.reduceat(chord_errors, first, axis=1)
        obstacle_reach = speeds[:, None] * reach[None, :] + block_bows
    for offset, bow in zip(offsets, bows):
        gx, gy = _disc_centre(states, offset)
        if not screened:
            # One block of every sample, for every obstacle.
            every = np.arange(len(radii))[:, None], np.arange(intervals)[None, :]
            least.add(
                np.arange(len(radii)), np.arange(len(times))[None, :], gx[None, :], gy[None, :], positions,
                bow[None, :], obstacle_bows(*every), obstacle_travel(*every), radii[:, None],
            )  # fmt: skip
            least.end_disc(times)
            continue
        disc_reach = np.hypot(gx[block_samples] - gx[middle][:, None], gy[block_samples] - gy[middle][:, None]).max(axis=1)
        disc_reach += np.maximum.reduceat(bow, first)
        apart = np.hypot(gx[middle][None, :] - positions[:, middle, 0], gy[middle][None, :] - positions[:, middle, 1])
        screen = (apart - disc_reach[None, :] - obstacle_reach - radii[:, None]).ravel()
        order = np.argsort(screen, kind="stable")
        bounds = screen[order]
        done = 0
        # The blocks whose bound is below the least sampled clearance so far, a batch at a time.
        while done < len(order) and bounds[done] < least.threshold():
            batch = max(len(radii), 2 * len(first))
            end = min(done + batch, int(np.searchsorted(bounds, least.threshold(), side="left")))
            obstacle, block = np.unravel_index(order[done:end], (len(radii), len(first)))
            samples, spans, rows = block_samples[block], block_intervals[block], obstacle[:, None]
            least.add(
                obstacle, samples, gx[samples], gy[samples], positions[rows, samples],
                bow[spans], obstacle_bows(rows, spans), obstacle_travel(rows, spans), radii[rows],
            )  # fmt: skip
            done = end
        least.end_disc(times)
    return least.sampled, least.time, least.obstacle, least.certified


class _Least:
    """The least sampled clearance, its time and obstacle, and the least certified bound, over the
    blocks evaluated so far. As over every sample at once: within a disc, ties go to the lowest
    obstacle and then the earliest sample (between blocks of a batch, to the first in the batch's
    order: equal clearances at two instants or obstacles are the one case where a screened
    evaluation may name another than the unscreened); a later disc replaces an earlier one's only
    when less."""

    def __init__(self) -> None:
        self.sampled, self.time, self.obstacle, self.certified = math.inf, 0.0, 0, math.inf
        # The current disc's least: (clearance, obstacle, sample).
        self.disc: tuple[float, int, int] = (math.inf, 0, 0)

    def threshold(self) -> float:
        """A block whose bound is at least this holds no least figure."""
        return min(self.sampled, self.disc[0])

    def add(
        self,
        obstacle: npt.NDArray[np.intp],
        samples: npt.NDArray[np.intp],
        gx: FloatArray,
        gy: FloatArray,
        positions: FloatArray,
        bow: FloatArray,
        obstacle_bows: FloatArray,
        obstacle_travel: FloatArray,
        radii: FloatArray,
    ) -> None:
        """Evaluates blocks sample by sample, a row per block of ``obstacle``: the sample indices,
        the disc's centre and the obstacle's ``positions`` at them (rows of one may serve all), the
        bows and the obstacle's travel over their intervals, and the radii."""
        rx, ry = gx - positions[..., 0], gy - positions[..., 1]
        distance = np.sqrt(rx * rx + ry * ry)
        gaps = distance - radii
        row, column = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        least = float(gaps[row, column])
        if least <= self.disc[0]:
            self.disc = min(self.disc, (least, int(obstacle[row]), int(np.broadcast_to(samples, gaps.shape)[row, column])))
        # A chord's distance from the origin lies between its nearer end's distance and that less
        # half its length: only the chords whose lower end could be the least need it exactly.
        margin = bow + obstacle_bows + radii
        nearer = np.minimum(distance[:, :-1], distance[:, 1:]) - margin
        travel = np.hypot(np.diff(gx, axis=1), np.diff(gy, axis=1)) + obstacle_travel
        candidates = np.nonzero(nearer - travel / 2.0 <= min(float(nearer.min()), self.certified))
        if len(candidates[0]):
            chords = _segment_distance(rx[:, :-1][candidates], ry[:, :-1][candidates], rx[:, 1:][candidates], ry[:, 1:][candidates])
            self.certified = min(self.certified, float((chords - margin[candidates]).min()))

    def end_disc(self, times: FloatArray) -> None:
        if self.disc[0] < self.sampled:
            self.sampled, self.obstacle, self.time = self.disc[0], self.disc[1], float(times[self.disc[2]])
        self.disc = (math.inf, 0, 0)


# Triples of disc, block and piece evaluated first in a batch of the static clearance's screening.
STATIC_FIRST = 4


def static_clearance(scenario: Scenario, states: FloatArray, bows: FloatArray) -> tuple[float, int]:
    """Certified least clearance of the footprint along the sampled ``states`` from the static
    pieces, each disc within its ``bows`` (discs, intervals) of its chord between samples, and the
    piece it is nearest to.

    Between two samples the disc centre's chord keeps the signed distance :func:`_chord_bound`
    gives from the ends' signed distances and the chord's length; the true centre is within the
    bow of the chord. Blocks of ``SCREEN_BLOCK`` intervals are screened first: a block's samples lie
    within a circle about its middle sample, so the piece's bounding circle, and then the piece
    itself, seen from the middle bound every figure of the block from below. Triples of disc, block
    and piece are evaluated sample by sample in the order of their bounds until no bound left is
    below the least figure found: the result is that of evaluating every sample."""
    offsets, radius = scenario.vehicle.footprint()
    geometry = scenario.static
    pieces = len(geometry)
    circles = geometry.circles()
    frames = geometry.edge_frames()
    intervals = len(states) - 1
    first = np.arange(0, intervals, SCREEN_BLOCK)
    block_samples = np.minimum(first[:, None] + np.arange(SCREEN_BLOCK + 1)[None, :], intervals)
    block_intervals = np.minimum(first[:, None] + np.arange(SCREEN_BLOCK)[None, :], intervals - 1)
    middle = block_samples[:, SCREEN_BLOCK // 2]
    # Every disc at once: its centres (discs, samples).
    gx, gy = _disc_centre(states, offsets[:, None])
    # Every sample of a block lies within `spread` of its middle, so every figure of the block,
    # the chord bound included (at least the nearer end's distance less half the chord, both
    # within `spread`), is at least the middle's distance less twice that, the bow and the radius.
    spread = np.hypot(gx[:, block_samples] - gx[:, middle, None], gy[:, block_samples] - gy[:, middle, None]).max(axis=2)
    reach = 2.0 * spread + np.maximum.reduceat(bows, first, axis=1) + radius  # (discs, blocks)
    apart = np.hypot(gx[:, middle, None] - circles[None, None, :, 0], gy[:, middle, None] - circles[None, None, :, 1])
    screen = (apart - circles[None, None, :, 2] - reach[..., None]).ravel()  # (discs x blocks x pieces)
    order = np.argsort(screen, kind="stable")
    bounds = screen[order]
    least, nearest, done = math.inf, 0, 0
    batch = len(offsets) * max(pieces, 4 * len(first))
    while done < len(order) and bounds[done] < least:
        end = min(done + batch, int(np.searchsorted(bounds, least, side="left")))
        disc, block, piece = np.unravel_index(order[done:end], (len(offsets), len(first), pieces))
        done = end
        # The piece itself from the block's middle, a tighter bound; triples are then evaluated in
        # its order, the nearest few first, so that the least found prunes the rest.
        seen = frame_distance(gx[disc, middle[block]], gy[disc, middle[block]], frames[:, piece]) - reach[disc, block]
        rank = np.argsort(seen, kind="stable")
        for chunk in (rank[:STATIC_FIRST], rank[STATIC_FIRST:]):
            chunk = chunk[seen[chunk] < least]
            if not len(chunk):
                continue
            discs, pairs, owners = disc[chunk, None], block[chunk], piece[chunk]
            samples = block_samples[pairs]
            x, y = gx[discs, samples], gy[discs, samples]
            distance = frame_distance(x, y, frames[:, owners, None])
            chord = np.hypot(np.diff(x, axis=1), np.diff(y, axis=1))
            certified = _chord_bound(distance[:, :-1], distance[:, 1:], chord) - bows[discs, block_intervals[pairs]] - radius
            position = int(np.argmin(certified))
            if certified.flat[position] < least:
                least, nearest = float(certified.flat[position]), int(owners[position // SCREEN_BLOCK])
    return least, nearest


def _chord_bound(start: FloatArray, end: FloatArray, chord: FloatArray) -> FloatArray:
    """A lower bound on a set's signed distance along a chord of length ``chord`` whose ends are at
    ``start`` and ``end``: the signed distance changes by at most the distance moved, so it stays
    above ``(start + end - chord) / 2``; and where both ends are more than half the chord away, no
    point of the chord is inside, and for the set's point q nearest to a chord point p(s),
    ``|p(s) - q|^2 >= min(start, end)^2 - chord^2 / 4``."""
    nearer = np.minimum(start, end)
    lipschitz = (start + end - chord) / 2.0
    with np.errstate(invalid="ignore"):
        outside = np.sqrt(nearer * nearer - chord * chord / 4.0)
    bound: FloatArray = np.where(nearer > chord / 2.0, np.maximum(outside, lipschitz), lipschitz)
    return bound


def _beyond(outside: FloatArray, bows: FloatArray) -> float:
    """The most a motion can get past edges between samples: ``outside`` is how far past each edge
    the samples are (edges, samples; negative inside), and between two samples the motion strays
    from its chord by at most ``4 bow u (1 - u)`` at the share ``u`` of the interval (``bows``, the
    bound at its middle)."""
    start, change = outside[..., :-1], np.diff(outside, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        share = np.clip(0.5 + change / (8.0 * bows), 0.0, 1.0)
    share = np.where(bows > 0.0, share, (change > 0).astype(np.float64))
    return float((start + change * share + 4.0 * bows * share * (1.0 - share)).max())


def _segment_distance(x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray) -> FloatArray:
    """The distance from the origin of each chord from ``(x0, y0)`` to ``(x1, y1)``."""
    dx, dy = x1 - x0, y1 - y0
    length = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.clip(-(x0 * dx + y0 * dy) / length, 0.0, 1.0)
    share = np.where(length > 0.0, share, 0.0)
    distance: FloatArray = np.hypot(x0 + share * dx, y0 + share * dy)
    return distance


def _disc_centre(states: FloatArray, offset: float | FloatArray) -> tuple[FloatArray, FloatArray]:
    return states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])
