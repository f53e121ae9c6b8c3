"""Stage 2: the optimal control problem of the paper (eqs. 1-6).

States ``[x, y, theta, v, phi]`` live at the NE + 1 nodes ``t_k = k h``, controls ``[a, omega]``
are held constant over each element ``[t_k, t_k+1)``, and each element's motion is integrated by
the scheme of :mod:`fsto.discretization` (RK4 with substeps by default, so that the nodes are the
motion the vehicle makes; the paper's explicit Euler as an option). The value of the controls *at*
t_f, which the terminal condition (4) fixes, acts on no element and is therefore not a variable:
the trajectory reports it as the goal's ``a`` and ``omega``.

Variables and constraints are ordered stage by stage, ``X_0, U_0, X_1, U_1, ..., X_NE``, with each
stage's dynamics gap first, so that fatrop's structure detection sees an optimal control problem.

One :class:`TrajectoryProblem` is built per :class:`ProblemShape`; everything that changes from plan
to plan (start, goal, obstacle positions, required distances, vehicle geometry, bounds, step) is a
parameter or a bound, so the symbolics are never rebuilt in the hot path.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import casadi as ca
import numpy as np
import numpy.typing as npt

from fsto._core import SolverDuals, Stage2Options, Stage2Problem
from fsto._core import node_gaps as _core_node_gaps
from fsto.discretization import SCHEMES, Scheme, element_map, substeps_for
from fsto.errors import LARGEST, SMALLEST, InvalidInputError, SolverError, is_count, is_number, require, shown
from fsto.model import FloatArray, Scenario
from fsto.motion import disc_acceleration

STATE_NAMES = ("x", "y", "theta", "v", "phi")
CONTROL_NAMES = ("a", "omega")
NX, NU = len(STATE_NAMES), len(CONTROL_NAMES)
INF = math.inf

Solver = Literal["ipopt", "fatrop", "riccati"]
SOLVERS: tuple[Solver, ...] = ("ipopt", "fatrop", "riccati")
CollisionRows = Literal["distance", "squared"]

# Added under the square roots of the distance rows (m^2): keeps their derivatives finite where an
# iterate puts a disc centre on an obstacle's; on both sides, so the row is exactly |c - o| >= d.
ROOT_SMOOTHING = 1e-6

# The most elements a horizon is cut into: the NLP's size grows with them, and beyond this no plan
# fits a real-time budget or a reasonable memory.
MAX_ELEMENTS = 10_000

# fatrop's initial barrier parameter from a rough path: far from the dynamics, a larger start keeps
# the iterates central.
FATROP_MU_INIT = 3.0
# The initial barrier parameter of a warm start (a previous solution shifted in time), for every
# solver: near a solution a small one keeps the iterates there. CasADi's fatrop interface takes
# primal values only, no multipliers.
WARM_MU_INIT = 0.0001
# The Riccati solver's initial barrier parameter, and the one it restarts from when the first solve
# does not converge: a large barrier crosses the slow nonconvex valleys the small one stalls in.
RICCATI_MU_INIT = 0.1
RICCATI_RESTART_MU = 10.0


@dataclass(frozen=True)
class OcpSettings:
    """How Stage 2 discretizes and solves the problem (``docs/benchmarks.md`` measures the choices).

    Discretization:

    - ``elements`` (2 to ``MAX_ELEMENTS`` = 10,000, default 80): NE of Table I.
    - ``max_element_s`` (s, > 0, or None; default 3): the longest element a plan discretizes with.
      On a horizon longer than ``elements`` x this, a plan takes ``ceil(t_f / max_element_s)``
      elements instead (:meth:`elements_for`; at most ``MAX_ELEMENTS``): over a long element the
      bicycle's motion is strongly nonlinear and the warm start far from it, and the solves stall
      (``docs/benchmarks.md``, growth). None: always ``elements``.
    - ``scheme`` ("rk4", default; or "euler"): how each element's motion is integrated with the
      controls held. "rk4" is classical Runge-Kutta in ``substeps`` equal steps (None, default:
      the fewest whose error over an element stays below ``integration_tolerance`` metres,
      :func:`fsto.discretization.substeps_for`); its nodes are the motion the vehicle makes.
      "euler" is the paper's first-order step, whose nodes the verifier rejects as not that motion.
    - ``integration_tolerance`` (m, > 0, default 6e-5): leaves to the solver the rest of the
      1e-4 m the verifier allows an element; one substep on Table II's 0.5 s elements.

    Rows (the footprint's discs, :meth:`fsto.Vehicle.footprint`, against each obstacle at every node):

    - ``collision_rows`` ("distance", default; or "squared", the paper's (2)): ``|c - o| >= d`` as
      ``sqrt(|c - o|^2 + e) - sqrt(d^2 + e) >= 0`` with unit gradients, or as
      ``|c - o|^2 - d^2 >= 0``, whose gradients grow with the distance and slow the solvers.
    - ``continuous_safety`` (default on; off: the paper's node-only constraint): each node keeps
      the distance (:func:`required_distances`) that keeps the motion between nodes clear.
    - ``safety_margin`` (m, >= 0, default 0.005): kept on top, room for solver tolerances.
    - ``keep_in_map`` (default on): the body's centre G stays in the map between nodes too.
    - ``elastic`` (default on) with ``elastic_penalty`` (per metre, > 0, default 1e3): each stage's
      collision rows share a slack ``s_k >= 0`` priced in the cost, so that the NLP stays feasible
      while the iterates pass through obstacles; an exact penalty, so a solution with zero slack
      solves the hard problem, and slack left shows in the verifier. The last node keeps hard rows.
    - ``terminal_safety`` (s, >= 0, default 0 = off; the paper's Section V.C): braking at ``a_max``
      from t_f, anywhere within its stopping distance, the vehicle stays ``safety_margin`` clear
      of every obstacle's predicted motion for that long, checked at ``terminal_samples`` (>= 2,
      default 21) instants with the obstacles' travel between them accounted for.
    - ``regularization`` (>= 0, default 0, as the paper): weight of ``h * sum(a^2 + omega^2)`` in
      the cost (5).

    Solvers (:meth:`attempts` gives the chain a plan tries):

    - ``solver`` ("riccati", default; "fatrop" or "ipopt"): the first solve. "riccati" is fsto's
      own (Rust: exact Hessian, Newton steps by a Riccati recursion over the elements, a filter
      line search), and imposes distance rows only; fatrop exploits the stage structure too.
    - ``max_iterations`` (>= 1, default 300) and ``tolerance`` (> 0, default 1e-6) of that solve.
    - ``barrier_init`` (> 0, default 0.1): the Riccati solver's first barrier parameter;
      ``restart_barrier`` (> 0 or None, default 10): it restarts once from there when that solve
      does not converge.
    - ``fallback`` (solvers, default fatrop then IPOPT): tried in turn, with up to
      ``fallback_iterations`` (>= 1, default 1000) iterations, while none converged: IPOPT's
      adaptive barrier crosses the slow valleys the others stall in. A plan tries them in an
      attempt of their own after its retries (:mod:`fsto.planner.strategy`).
    - ``screen_from`` (disc-obstacle pairs, >= 1, or None for never; default 20) and
      ``screen_margin`` (m, > 0, default 5): with that many pairs (obstacles times footprint
      discs) the Riccati solver keeps, at each node, the rows of only the pairs that come within
      twice ``screen_margin`` of what their rows require of the warm start's discs at the nodes
      within ``SCREEN_WINDOW_S`` (5 s) of it. A pair whose row the solution then breaks or comes
      within half the margin of joins, and the solve resumes (from the solution and its
      multipliers if it breaks none of the joining rows, else from the warm start), up to
      ``SCREEN_ROUNDS`` times, then runs with every row. A solution is one of the whole problem;
      the verifier checks every obstacle anyway. With more than
      ``CASADI_OBSTACLE_SLOTS`` (32) obstacles the fallbacks hold rows for that many, the nearest
      to the warm start (one solver per count, not per scene), and a solution that breaks a
      left-out obstacle's rows has not converged.

    Size:

    - ``max_collision_rows`` (>= 1, default 50,000): the most collision rows (elements x footprint
      discs x obstacles) a plan may build; a larger problem is refused up front with an
      :class:`fsto.InvalidInputError`, since a solver's build time and memory grow with its rows
      (some 20 s and gigabytes for CasADi at 80,000).
    """

    elements: int = 80
    max_element_s: float | None = 3.0
    scheme: Scheme = "rk4"
    substeps: int | None = None
    integration_tolerance: float = 6e-5
    solver: Solver = "riccati"
    continuous_safety: bool = True
    safety_margin: float = 0.005
    keep_in_map: bool = True
    regularization: float = 0.0
    max_iterations: int = 300
    tolerance: float = 1e-6
    collision_rows: CollisionRows = "distance"
    elastic: bool = True
    elastic_penalty: float = 1e3
    fallback: tuple[Solver, ...] = ("fatrop", "ipopt")
    fallback_iterations: int = 1000
    max_collision_rows: int = 50_000
    terminal_safety: float = 0.0
    terminal_samples: int = 21
    barrier_init: float = RICCATI_MU_INIT
    restart_barrier: float | None = RICCATI_RESTART_MU
    screen_from: int | None = 20
    screen_margin: float = 5.0

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, expected: str) -> None:
            require(ok, f"OcpSettings.{name}", f"must be {expected}, got {shown(getattr(self, name))}")

        check("elements", is_count(self.elements, 2) and self.elements <= MAX_ELEMENTS, f"an integer from 2 to {MAX_ELEMENTS}")
        check(
            "max_element_s",
            self.max_element_s is None or (is_number(self.max_element_s) and SMALLEST <= self.max_element_s <= LARGEST),
            "None or seconds > 0",
        )
        check("scheme", self.scheme in SCHEMES, f"one of {SCHEMES}")
        check("substeps", self.substeps is None or is_count(self.substeps, 1), "None or an integer >= 1")
        check("integration_tolerance", is_number(self.integration_tolerance) and self.integration_tolerance > 0, "a finite number > 0")
        check("solver", self.solver in SOLVERS, f"one of {SOLVERS}")
        for name in ("safety_margin", "regularization", "terminal_safety"):
            check(name, is_number(getattr(self, name)) and 0 <= getattr(self, name) <= LARGEST, f"a number from 0 to {LARGEST:g}")
        for name in ("continuous_safety", "keep_in_map", "elastic"):
            check(name, isinstance(getattr(self, name), bool), "True or False")
        check("max_iterations", is_count(self.max_iterations, 1), "an integer >= 1")
        check("fallback_iterations", is_count(self.fallback_iterations, 1), "an integer >= 1")
        check("max_collision_rows", is_count(self.max_collision_rows, 1), "an integer >= 1")
        check("tolerance", is_number(self.tolerance) and self.tolerance > 0, "a finite number > 0")
        check("collision_rows", self.collision_rows in ("distance", "squared"), "'distance' or 'squared'")
        check(
            "fallback",
            isinstance(self.fallback, tuple) and all(name in SOLVERS for name in self.fallback),
            f"a tuple of solvers among {SOLVERS}",
        )
        require(
            not (self.collision_rows == "squared" and "riccati" in (self.solver, *self.fallback)),
            "OcpSettings.collision_rows",
            "the riccati solver imposes distance collision rows only; use collision_rows='distance' or another solver",
        )
        check("terminal_samples", is_count(self.terminal_samples, 2), "an integer >= 2")
        check("barrier_init", is_number(self.barrier_init) and self.barrier_init > 0, "a finite number > 0")
        check(
            "restart_barrier",
            self.restart_barrier is None or (is_number(self.restart_barrier) and self.restart_barrier > 0),
            "None or a finite number > 0",
        )
        check("elastic_penalty", is_number(self.elastic_penalty) and self.elastic_penalty > 0, "a finite number > 0")
        check("screen_from", self.screen_from is None or is_count(self.screen_from, 1), "None or an integer >= 1")
        check("screen_margin", is_number(self.screen_margin) and SMALLEST <= self.screen_margin <= LARGEST, "metres > 0")

    def attempts(self) -> tuple[OcpSettings, ...]:
        """The solves a plan tries in turn: these settings, for the Riccati solver a restart from
        ``restart_barrier``, then each other fallback solver with the fallback's iteration cap."""
        return _attempts(self)

    def elements_for(self, scenario: Scenario) -> int:
        """NE a plan of ``scenario`` discretizes with: ``elements``, or more where its elements
        would be longer than ``max_element_s``."""
        if self.max_element_s is None:
            return self.elements
        return min(MAX_ELEMENTS, max(self.elements, math.ceil(scenario.horizon / self.max_element_s - 1e-9)))

    def substeps_for(self, scenario: Scenario) -> int:
        """The RK4 substeps per element on ``scenario`` (1 with Euler)."""
        if self.scheme == "euler":
            return 1
        if self.substeps is not None:
            return self.substeps
        return substeps_for(scenario.vehicle, scenario.horizon / self.elements, self.integration_tolerance)

    @classmethod
    def paper(cls, solver: Solver = "ipopt") -> OcpSettings:
        """The formulation exactly as published: explicit Euler, node-only collision constraints,
        no extras."""
        return cls(
            scheme="euler",
            solver=solver,
            continuous_safety=False,
            safety_margin=0.0,
            keep_in_map=False,
            collision_rows="squared",
            elastic=False,
            fallback=(),
            max_element_s=None,
        )


@functools.lru_cache(maxsize=256)
def _attempts(settings: OcpSettings) -> tuple[OcpSettings, ...]:
    # Settings are frozen and each plan asks again: cached, and bounded, since a service may make
    # settings on the fly.
    restart = (
        [replace(settings, barrier_init=settings.restart_barrier)]
        if settings.solver == "riccati" and settings.restart_barrier is not None
        else []
    )
    others = dict.fromkeys(solver for solver in settings.fallback if solver != settings.solver)
    return (settings, *restart, *(replace(settings, solver=solver, max_iterations=settings.fallback_iterations) for solver in others))


@dataclass(frozen=True)
class ProblemShape:
    """What decides the symbolic structure; one solver is built per distinct shape.
    ``terminal_samples`` is 0 without terminal safety; ``warm`` solvers start from a small barrier
    parameter (:data:`WARM_MU_INIT`); ``polygon_slots`` and ``polygon_vertices``: the static pieces
    the CasADi formulations hold rows for (:func:`polygon_slots`)."""

    elements: int
    obstacles: int
    solver: Solver
    max_iterations: int
    tolerance: float
    collision_rows: CollisionRows = "distance"
    elastic: bool = False
    discs: int = 1
    terminal_samples: int = 0
    warm: bool = False
    scheme: Scheme = "rk4"
    substeps: int = 1
    polygon_slots: int = 0
    polygon_vertices: int = 0

    @classmethod
    def of(cls, scenario: Scenario, settings: OcpSettings) -> ProblemShape:
        terminal = settings.terminal_samples if settings.terminal_safety > 0 else 0
        # The Riccati solver takes the pieces as data; the CasADi formulations hold slots for them.
        slots, vertices = polygon_slots(scenario) if settings.solver != "riccati" else (0, 0)
        return cls(
            settings.elements,
            obstacle_slots(scenario, settings),
            settings.solver,
            settings.max_iterations,
            settings.tolerance,
            settings.collision_rows,
            settings.elastic,
            scenario.vehicle.discs,
            terminal,
            scheme=settings.scheme,
            substeps=settings.substeps_for(scenario),
            polygon_slots=slots,
            polygon_vertices=vertices,
        )


@dataclass(frozen=True)
class Guess:
    """Initial values for every NLP variable: states (NE + 1, 5) and controls (NE, 2). ``duals``:
    the Riccati solver's slacks and multipliers at a solution of the same shape and how many
    elements this guess shifts it by; that solver then starts its duals there too."""

    states: FloatArray
    controls: FloatArray
    duals: tuple[SolverDuals, int] | None = None


@dataclass(frozen=True)
class OcpSolution:
    """A solve's outcome. ``cost``: the objective without the elastic slacks' penalty, that is the
    paper's cost (5) plus any regularization; a verified trajectory may keep slack within the
    margins its rows hold beyond the true clearance, which is no collision. ``duals``: the Riccati
    solver's, for a later warm start (:class:`Guess`)."""

    converged: bool
    return_status: str
    iterations: int
    cost: float
    states: FloatArray
    controls: FloatArray
    time_s: float
    duals: SolverDuals | None = None


def collision_row(squared_gap: Any, distance: Any, form: CollisionRows) -> Any:
    """The row that is >= 0 exactly when a centre ``sqrt(squared_gap)`` away from an obstacle keeps
    ``distance`` from it, in either form of :attr:`OcpSettings.collision_rows`; for CasADi
    expressions and plain numbers alike."""
    if form == "distance":
        return ca.sqrt(squared_gap + ROOT_SMOOTHING) - ca.sqrt(distance**2 + ROOT_SMOOTHING)
    return squared_gap - distance**2


def node_times(scenario: Scenario, elements: int) -> FloatArray:
    return np.linspace(0.0, scenario.horizon, elements + 1)


def required_distances(scenario: Scenario, times: FloatArray, settings: OcpSettings, positions: FloatArray | None = None) -> FloatArray:
    """Distance (discs, obstacles, nodes) between each footprint disc's centre and each obstacle
    centre that node k must keep; ``positions``: the obstacles' at ``times``, if already known.

    On an element the chord between a disc centre's and an obstacle's places at the nodes,
    ``p(s) = (1 - s) p_k + s p_k+1``, obeys ``|p(s)|^2 >= min(|p_k|^2, |p_k+1|^2) - |p_k+1 - p_k|^2 / 4``.
    Requiring ``D^2 = (R + r + e)^2 + delta^2 / 4`` at both ends, with ``delta`` bounding the offset's
    change over the element, keeps the chords ``R + r + e`` apart; ``e`` covers how far the true
    obstacle strays from its chord over each element (:meth:`fsto.Bezier.chord_errors`), how far
    the disc centre strays from its chord at the vehicle's bounds (``|accel| h^2 / 8``,
    :func:`fsto.motion.disc_acceleration`), and the safety margin.
    """
    offsets, radius = scenario.vehicle.footprint()
    if not settings.continuous_safety:
        radii = radius + scenario.obstacle_radii()[None, :, None]
        return np.broadcast_to(radii + settings.safety_margin, (len(offsets), len(scenario.obstacles), len(times))).copy()
    h = float(times[1] - times[0])
    ego_step, ego_bow = _disc_motion_bounds(scenario, h, offsets)
    at = scenario.obstacle_positions(times) if positions is None else positions
    return _keep_apart(scenario, times, at, ego_step, ego_bow, settings.safety_margin)


def terminal_requirements(scenario: Scenario, settings: OcpSettings) -> tuple[FloatArray, FloatArray]:
    """For terminal safety: the obstacles' predicted positions (obstacles, samples, 2) at the
    ``terminal_samples`` instants of ``[t_f, t_f + terminal_safety]``, and the distance (discs,
    obstacles, samples) each footprint disc's centre at t_f must keep from them.

    Braking at ``a_max`` from the goal speed with the steering held, P travels
    ``b = v_f^2 / (2 a_max)`` and a disc centre at offset d at most ``b sqrt(1 + (d tan phi_f / L)^2)``,
    so the disc stays in a ball of that radius around its place at t_f whatever the heading. Between
    two samples an obstacle stays within its chord-error bound of a chord of length c, whose points
    lie at least ``sqrt(D^2 - c^2 / 4)`` from a point D away from both ends."""
    vehicle, goal = scenario.vehicle, scenario.goal
    offsets, _ = vehicle.footprint()
    times = scenario.horizon + np.linspace(0.0, settings.terminal_safety, settings.terminal_samples)
    positions = scenario.obstacle_positions(times)
    braking = goal.v**2 / (2.0 * vehicle.a_max) * np.sqrt(1.0 + (offsets * math.tan(abs(goal.phi)) / vehicle.wheelbase) ** 2)
    # The disc is anywhere in its ball, not on a chord: it adds no travel between samples.
    return positions, _keep_apart(scenario, times, positions, np.zeros_like(offsets), braking, settings.safety_margin)


def polygon_distances(scenario: Scenario, times: FloatArray, settings: OcpSettings) -> FloatArray:
    """Distance (discs, nodes) each footprint disc's centre keeps from every static polygon at the
    nodes. The bound of :func:`required_distances` holds for the distance to any set, not only to
    a point: for the point q of the polygon nearest to the chord's point p(s), ``|p(s) - q|^2 >=
    min(|p_k - q|^2, |p_k+1 - q|^2) - |p_k+1 - p_k|^2 / 4``, and each end is at least its distance
    from the polygon. So a node keeps ``sqrt((R + e)^2 + delta^2 / 4)``, ``delta`` the disc's travel
    over an element and ``e`` its bow and the margin; with terminal safety the last node keeps the
    braking distance too (the polygons stand still)."""
    offsets, radius = scenario.vehicle.footprint()
    if not settings.continuous_safety:
        return np.full((len(offsets), len(times)), radius + settings.safety_margin)
    h = float(times[1] - times[0])
    ego_step, ego_bow = _disc_motion_bounds(scenario, h, offsets)
    keep = np.sqrt((radius + ego_bow + settings.safety_margin) ** 2 + ego_step**2 / 4.0)
    distances = np.repeat(keep[:, None], len(times), axis=1)
    if settings.terminal_safety > 0:
        vehicle, goal = scenario.vehicle, scenario.goal
        braking = goal.v**2 / (2.0 * vehicle.a_max) * np.sqrt(1.0 + (offsets * math.tan(abs(goal.phi)) / vehicle.wheelbase) ** 2)
        distances[:, -1] = np.maximum(distances[:, -1], radius + braking + settings.safety_margin)
    return distances


def piece_gaps(scenario: Scenario, states: FloatArray, distances: FloatArray, limit: float) -> FloatArray:
    """Per static piece, the least over nodes and discs of its distance from the disc centres of
    ``states`` less what the rows require (``distances``, discs x nodes); infinite for the pieces
    whose bounding circle keeps them ``limit`` farther than that at every node, left unmeasured.
    The core measures them as Stage 2's rows do (``rust/src/geometry.rs``)."""
    if not scenario.static:
        return np.full(0, math.inf)
    gaps: FloatArray = scenario.static.core_pieces().least_gaps(*disc_centres(scenario, states), distances, limit)
    return gaps


def disc_centres(scenario: Scenario, states: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The footprint discs' centres at ``states`` (nodes, 5): x and y, (discs, nodes) each."""
    offsets = scenario.vehicle.footprint()[0][:, None]
    return states[:, 0] + offsets * np.cos(states[:, 2]), states[:, 1] + offsets * np.sin(states[:, 2])


# The CasADi formulations hold rows for this many static pieces, the nearest to the warm start
# (fewer when the scene has fewer), each padded to a vertex count among POLYGON_VERTEX_COUNTS: a
# solver is built per count, not per scene.
CASADI_POLYGON_SLOTS = 16
POLYGON_VERTEX_COUNTS = (4, 8, 16, 32, 64)
# Where an empty slot's triangle stands: far beyond any map, within fsto's working range.
_FAR = 1e5


def polygon_slots(scenario: Scenario) -> tuple[int, int]:
    """The CasADi formulations' polygon slots and vertex count per slot for ``scenario``."""
    pieces = len(scenario.static)
    if not pieces:
        return 0, 0
    most = scenario.static.padded()[0].shape[1]
    return min(pieces, CASADI_POLYGON_SLOTS), next(count for count in POLYGON_VERTEX_COUNTS if count >= most)


# With screening (``OcpSettings.screen_from``) and more obstacles than this, the CasADi
# formulations hold rows for this many, those nearest to the warm start: build time, memory and
# time per iteration grow with the rows, and with every obstacle of a big scene the fallbacks
# took seconds to build and hundreds of megabytes (docs/benchmarks.md). One solver per count.
CASADI_OBSTACLE_SLOTS = 32


def obstacle_slots(scenario: Scenario, settings: OcpSettings) -> int:
    """How many obstacles the formulation of ``settings.solver`` holds rows for on ``scenario``:
    all of them for the Riccati solver, which screens them itself per solve, and without
    screening; else at most :data:`CASADI_OBSTACLE_SLOTS`."""
    count = len(scenario.obstacles)
    if settings.solver == "riccati" or settings.screen_from is None or count * scenario.vehicle.discs < settings.screen_from:
        return count
    return min(count, CASADI_OBSTACLE_SLOTS)


def polygon_row(centre_x: Any, centre_y: Any, vertices: Any, normals: Any, required: Any) -> Any:
    """The CasADi row that is >= 0 exactly when a centre keeps ``required`` from a convex polygon of
    ``vertices`` and edge ``normals`` (m x 2 each; repeated last vertices add edges of no length):
    outside, ``sqrt(d^2 + e) - sqrt(required^2 + e)`` with d the distance to the nearest edge; inside,
    the (negative) largest edge-line distance plus ``sqrt(e)``, which meets it on the boundary. The
    Riccati solver's rows (Rust, ``polygon_clearance``) take the same values."""
    count = vertices.shape[0]
    lines, squares = [], []
    for e in range(count):
        ax, ay = vertices[e, 0], vertices[e, 1]
        ex, ey = vertices[(e + 1) % count, 0] - ax, vertices[(e + 1) % count, 1] - ay
        rx, ry = centre_x - ax, centre_y - ay
        share = ca.fmin(ca.fmax((rx * ex + ry * ey) / ca.fmax(ex * ex + ey * ey, 1e-300), 0.0), 1.0)
        squares.append((rx - share * ex) ** 2 + (ry - share * ey) ** 2)
        lines.append(normals[e, 0] * rx + normals[e, 1] * ry)
    line, square = ca.mmax(ca.vertcat(*lines)), ca.mmin(ca.vertcat(*squares))
    floor = ca.sqrt(required**2 + ROOT_SMOOTHING)
    return ca.if_else(line > 0, ca.sqrt(square + ROOT_SMOOTHING) - floor, line + math.sqrt(ROOT_SMOOTHING) - floor)


def _slot_parameters(scenario: Scenario, shape: ProblemShape, states: FloatArray, walls: FloatArray) -> FloatArray:
    """The vertices and normals (slots, m, 2 each, flattened) of the pieces nearest to ``states``,
    empty slots holding a far triangle."""
    slots, count = shape.polygon_slots, shape.polygon_vertices
    vertices = np.empty((slots, count, 2))
    normals = np.empty((slots, count, 2))
    far = np.array([[_FAR, _FAR], [_FAR + 1.0, _FAR], [_FAR, _FAR + 1.0]])
    far_normals = np.array([[0.0, -1.0], [math.sqrt(0.5), math.sqrt(0.5)], [-1.0, 0.0]])
    gaps = piece_gaps(scenario, states, walls, math.inf)
    order = np.argsort(gaps, kind="stable")[:slots]
    all_vertices, all_normals = scenario.static.padded()
    for slot in range(slots):
        # A piece's padding repeats its last vertex and the closing edge's normal: so does a slot's.
        corners, lines = (all_vertices[order[slot]], all_normals[order[slot]]) if slot < len(order) else (far, far_normals)
        m = len(corners)
        vertices[slot, :m], vertices[slot, m:] = corners, corners[-1]
        normals[slot, :m], normals[slot, m:] = lines, lines[-1]
    return np.concatenate([vertices.ravel(), normals.ravel()])


def _keep_apart(
    scenario: Scenario, times: FloatArray, positions: FloatArray, ego_step: FloatArray, ego_spread: FloatArray, margin: float
) -> FloatArray:
    """The distance ``sqrt((R + r + e)^2 + delta^2 / 4)`` (discs, obstacles, samples) that keeps a
    footprint disc and an obstacle ``margin`` apart between consecutive ``times``. ``e`` adds the
    obstacle's chord error, each disc's ``ego_spread`` and the margin; ``delta`` the most their
    offset moves: each disc's ``ego_step`` plus the obstacle's travel between its ``positions``
    (obstacles, samples, 2). A sample bounds both the interval before it and the one after it,
    so it keeps the larger of their figures."""
    _, radius = scenario.vehicle.footprint()
    radii = radius + scenario.obstacle_radii()[None, :, None]
    bows = scenario.obstacle_chord_errors(times[:-1], times[1:])[None]
    travel = np.diff(positions, axis=1)
    delta = ego_step[:, None, None] + np.hypot(travel[..., 0], travel[..., 1])[None]
    keep = radii + _either_side(bows) + ego_spread[:, None, None] + margin
    # An obstacle too fast for floating point (a waypoint 1 m on in 1e-300 s) needs an infinite
    # distance, which the proofs and the solvers' input checks then report.
    with np.errstate(over="ignore"):
        distances: FloatArray = np.sqrt(keep**2 + _either_side(delta) ** 2 / 4.0)
    return distances


def _either_side(per_interval: FloatArray) -> FloatArray:
    """Per sample, the larger of the figures (along the last axis) of the intervals on either side."""
    per_sample = np.empty((*per_interval.shape[:-1], per_interval.shape[-1] + 1))
    per_sample[..., 0], per_sample[..., -1] = per_interval[..., 0], per_interval[..., -1]
    np.maximum(per_interval[..., :-1], per_interval[..., 1:], out=per_sample[..., 1:-1])
    return per_sample


def map_inset(scenario: Scenario, settings: OcpSettings) -> float:
    """How far inside the map G must stay at the nodes so that it stays inside between them."""
    if not settings.continuous_safety:
        return settings.safety_margin
    offset = np.array([scenario.vehicle.centre_offset])
    return float(_disc_motion_bounds(scenario, scenario.horizon / settings.elements, offset)[1][0]) + settings.safety_margin


def _disc_motion_bounds(scenario: Scenario, h: float, offsets: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Over one element, for disc centres at ``offsets`` ahead of P: the most each can move (its
    speed is at most ``v_max sqrt(1 + (d tan(phi_max) / L)^2)``), and the most it can stray from its
    chord, ``|accel| h^2 / 8`` at the vehicle's bounds."""
    vehicle = scenario.vehicle
    steer = math.tan(vehicle.phi_max)
    speed = vehicle.v_max * np.sqrt(1.0 + (offsets * steer / vehicle.wheelbase) ** 2)
    acceleration = disc_acceleration(vehicle.v_max, steer, vehicle.a_max, vehicle.omega_max, offsets, vehicle.wheelbase)
    return h * speed, acceleration * h**2 / 8.0


class TrajectoryProblem:
    """The discretized OCP for one :class:`ProblemShape`, with its NLP solver built once.

    Not thread-safe: CasADi functions keep per-call workspaces, so give each thread its own (the
    :class:`fsto.Planner` does).
    """

    def __init__(self, shape: ProblemShape) -> None:
        started = time.perf_counter()
        self.shape = shape
        self._stopper: _DeadlineStop | None = None
        if shape.solver == "riccati":
            # The Rust solver takes the problem as plain data at every call: nothing to build.
            self.build_time_s = 0.0
            return
        ne, n_obs, n_discs, n_term = shape.elements, shape.obstacles, shape.discs, shape.terminal_samples
        start = ca.SX.sym("start", NX + NU)  # x0..phi0, a0, omega0
        target = ca.SX.sym("target", 5)  # x_f, y_f, theta_f, v_f, phi_f
        # h, wheelbase, regularization weight, slack penalty, centre offset, 1 where the slack relaxes the map rows
        geometry = ca.SX.sym("geometry", 6)
        offsets = ca.SX.sym("offsets", n_discs)  # footprint disc centres ahead of P
        # Per obstacle two rows x_i, y_i, a column per node; distances: a row per disc and obstacle.
        obstacles = ca.SX.sym("obstacles", 2 * n_obs, ne + 1)
        distances = ca.SX.sym("distances", max(n_discs * n_obs, 1), ne + 1)
        terminal_obstacles = ca.SX.sym("terminal_obstacles", 2 * n_obs, n_term)
        terminal_distances = ca.SX.sym("terminal_distances", n_discs * n_obs, n_term)
        h, wheelbase, reg = geometry[0], geometry[1], geometry[2]

        state, control = ca.SX.sym("state", NX), ca.SX.sym("control", NU)
        x, y, theta = state[0], state[1], state[2]
        advanced = element_map(state, control, h, wheelbase, shape.scheme, shape.substeps, cos=ca.cos, sin=ca.sin, tan=ca.tan)
        step = ca.Function("element", [state, control, geometry], [ca.vertcat(*advanced)])
        discs = ca.Function("discs", [state, offsets], [ca.horzcat(x + offsets * ca.cos(theta), y + offsets * ca.sin(theta))])

        states = [ca.SX.sym(f"X{k}", NX) for k in range(ne + 1)]
        controls = [ca.SX.sym(f"U{k}", NU) for k in range(ne)]
        slacks = [ca.SX.sym(f"S{k}") for k in range(ne)] if shape.elastic else []
        variables: list[ca.SX] = []
        rows: list[ca.SX] = []
        equality: list[bool] = []
        # Rows are equalities (= 0), collision rows (>= 0) or map rows (G_x + s, G_x - s, G_y + s, G_y - s
        # with the stage's slack s, bounded per call from one side each).
        lower: list[float] = []
        upper: list[float] = []
        self._map_x_rows: list[int] = []

        def add(expression: ca.SX, kind: Literal["equality", "collision", "map"]) -> None:
            if kind == "map":
                self._map_x_rows.append(len(lower))
            rows.append(expression)
            size = expression.numel()
            equality.extend([kind == "equality"] * size)
            lower.extend([0.0] * size)
            upper.extend([0.0 if kind == "equality" else INF] * size)

        def clearance_rows(centres: ca.SX, positions: ca.SX, required: ca.SX, slack: ca.SX | float) -> None:
            ox, oy = positions[0::2], positions[1::2]
            for j in range(n_discs):
                gap = (centres[j, 0] - ox) ** 2 + (centres[j, 1] - oy) ** 2
                add(collision_row(gap, required[j * n_obs : (j + 1) * n_obs], shape.collision_rows) + slack, "collision")

        n_slots, n_corners = shape.polygon_slots, shape.polygon_vertices
        # Per slot the vertices, then per slot the normals, each (m, 2) row-major; a row per disc.
        walls = ca.SX.sym("walls", 2 * 2 * n_slots * n_corners)
        wall_distances = ca.SX.sym("wall_distances", n_discs if n_slots else 0, ne + 1)
        if n_slots:
            corner, normal, required_sym = ca.SX.sym("corner", n_corners, 2), ca.SX.sym("normal", n_corners, 2), ca.SX.sym("required")
            point = ca.SX.sym("point", 2)
            wall_row = ca.Function(
                "wall_row", [point, corner, normal, required_sym], [polygon_row(point[0], point[1], corner, normal, required_sym)]
            )
            size = 2 * n_corners
            slot_corners = [ca.reshape(walls[i * size : (i + 1) * size], 2, n_corners).T for i in range(n_slots)]
            slot_normals = [ca.reshape(walls[(n_slots + i) * size : (n_slots + i + 1) * size], 2, n_corners).T for i in range(n_slots)]

        def path_rows(k: int, slack: ca.SX | float) -> None:
            centres = discs(states[k], offsets)
            if n_obs:
                clearance_rows(centres, obstacles[:, k], distances[:, k], slack)
            for j in range(n_discs if n_slots else 0):
                centre_j = centres[j, :].T
                for i in range(n_slots):
                    add(wall_row(centre_j, slot_corners[i], slot_normals[i], wall_distances[j, k]) + slack, "collision")
            centre, relax = discs(states[k], geometry[4]), geometry[5] * slack
            add(ca.vertcat(centre[0, 0] + relax, centre[0, 0] - relax, centre[0, 1] + relax, centre[0, 1] - relax), "map")

        for k in range(ne):
            variables += [states[k], controls[k], *slacks[k : k + 1]]
            add(states[k + 1] - step(states[k], controls[k], geometry), "equality")
            if k == 0:
                add(ca.vertcat(states[0], controls[0]) - start, "equality")
            else:
                path_rows(k, slacks[k] if shape.elastic else 0.0)
        variables.append(states[ne])
        # The last node has no slack: fatrop's last stage carries states only.
        path_rows(ne, 0.0)
        for sample in range(n_term if n_obs else 0):
            clearance_rows(discs(states[ne], offsets), terminal_obstacles[:, sample], terminal_distances[:, sample], 0.0)
        add(states[ne][3:5] - target[3:5], "equality")
        self._lower_g, self._upper_g = np.array(lower), np.array(upper)

        final = states[ne]
        cost = (final[0] - target[0]) ** 2 + (final[1] - target[1]) ** 2 + (final[2] - target[2]) ** 2
        cost += reg * h * ca.sumsqr(ca.horzcat(*controls))
        if shape.elastic:
            cost += geometry[3] * ca.sum1(ca.vertcat(*slacks))
        parameters = ca.vertcat(
            start, target, geometry, offsets, ca.vec(obstacles), ca.vec(distances), ca.vec(terminal_obstacles), ca.vec(terminal_distances),
            walls, ca.vec(wall_distances),
        )  # fmt: skip
        nlp = {"x": ca.vertcat(*variables), "p": parameters, "f": cost, "g": ca.vertcat(*rows)}
        self.n_variables = int(nlp["x"].numel())
        self.n_rows = int(nlp["g"].numel())
        options = _solver_options(shape, equality)
        # IPOPT asks this callback after every iteration and stops when it says so; fatrop does
        # not call it, so a deadline bounds fatrop through the iteration cap of its shape instead.
        if shape.solver == "ipopt":
            self._stopper = _DeadlineStop(self.n_variables, self.n_rows, int(parameters.numel()))
            options["iteration_callback"] = self._stopper
        self.solver = ca.nlpsol("stage2", shape.solver, nlp, options)
        self.build_time_s = time.perf_counter() - started

    def solve(
        self,
        scenario: Scenario,
        settings: OcpSettings,
        guess: Guess,
        obstacle_positions: FloatArray,
        distances: FloatArray,
        deadline: float | None = None,
        terminal: tuple[FloatArray, FloatArray] | None = None,
    ) -> OcpSolution:
        """Solves for one scenario; ``obstacle_positions`` (obstacles, NE + 1, 2) and ``distances``
        (discs, obstacles, NE + 1) at the nodes, and with terminal safety ``terminal``, what
        :func:`terminal_requirements` gives. IPOPT stops after the iteration that passes
        ``deadline`` (a ``time.perf_counter()`` instant)."""
        ne, n_obs = self.shape.elements, self.shape.obstacles
        vehicle, start, goal = scenario.vehicle, scenario.start, scenario.goal
        if (vehicle.discs, obstacle_slots(scenario, settings)) != (self.shape.discs, n_obs) or (terminal is None) != (
            self.shape.terminal_samples == 0
        ):
            raise ValueError(f"this solver was built for {self.shape}, which the scenario or its terminal rows do not fit")
        if self.shape.solver != "riccati" and polygon_slots(scenario) != (self.shape.polygon_slots, self.shape.polygon_vertices):
            raise ValueError(f"this solver was built for {self.shape}, which the scenario's static geometry does not fit")
        h = scenario.horizon / ne
        every = len(scenario.obstacles)
        terminal_positions, terminal_distances = (
            terminal if terminal is not None else (np.zeros((every, 0, 2)), np.zeros((vehicle.discs, every, 0)))
        )
        if self.shape.solver == "riccati":
            return self._solve_riccati(
                scenario, settings, guess, obstacle_positions, distances, deadline, terminal_positions, terminal_distances
            )
        all_positions, all_distances, all_terminal, all_terminal_distances = (
            obstacle_positions, distances, terminal_positions, terminal_distances
        )  # fmt: skip
        kept = np.ones(every, dtype=bool)
        if n_obs < every:
            # The slots hold the obstacles nearest to the warm start; the rest are checked afterwards.
            gaps = obstacle_gaps(scenario, guess.states, all_positions, all_distances, all_terminal, all_terminal_distances)
            kept[:] = False
            kept[np.argsort(gaps, kind="stable")[:n_obs]] = True
            obstacle_positions, distances = all_positions[kept], all_distances[:, kept]
            terminal_positions, terminal_distances = all_terminal[kept], all_terminal_distances[:, kept]
        required = np.zeros((max(vehicle.discs * n_obs, 1), ne + 1))
        required[: vehicle.discs * n_obs] = distances.reshape(-1, ne + 1)
        parameters = np.concatenate(
            [
                [start.x, start.y, start.theta, start.v, start.phi, start.a, start.omega],
                [goal.x, goal.y, goal.theta, goal.v, goal.phi],
                [
                    h,
                    vehicle.wheelbase,
                    settings.regularization,
                    settings.elastic_penalty,
                    vehicle.centre_offset,
                    float(self._map_slacked(scenario, settings)),
                ],
                vehicle.footprint()[0],
                _interleave(obstacle_positions).ravel(order="F"),
                required.ravel(order="F"),
                _interleave(terminal_positions).ravel(order="F"),
                terminal_distances.reshape(vehicle.discs * n_obs, self.shape.terminal_samples).ravel(order="F"),
                *self._wall_parameters(scenario, settings, guess),
            ]
        )
        state_bound = np.array([INF, INF, INF, vehicle.v_max, vehicle.phi_max])
        control_bound = np.array([vehicle.a_max, vehicle.omega_max])
        stage_upper = np.concatenate([state_bound, control_bound, [INF] if self.shape.elastic else []])
        upper = np.concatenate([np.tile(stage_upper, ne), state_bound])
        lower = -upper
        stage_width = len(stage_upper)
        if self.shape.elastic:
            lower[NX + NU : -NX : stage_width] = 0.0
        lower_g, upper_g = self._row_bounds(scenario, settings)
        slack_guess = [np.zeros((ne, 1))] if self.shape.elastic else []
        initial = np.concatenate([np.hstack([guess.states[:-1], guess.controls, *slack_guess]).ravel(), guess.states[-1]])
        if self._stopper is not None:
            self._stopper.arm(deadline)
        started = time.perf_counter()
        try:
            solution = self.solver(x0=initial, p=parameters, lbx=lower, ubx=upper, lbg=lower_g, ubg=upper_g)
        except RuntimeError as err:
            raise SolverError(f"the {self.shape.solver} solver stopped with an error: {str(err).splitlines()[-1]}") from err
        elapsed = time.perf_counter() - started
        stats = self.solver.stats()
        values = np.asarray(solution["x"]).ravel()
        stages = values[:-NX].reshape(ne, stage_width)
        states = np.vstack([stages[:, :NX], values[-NX:]])
        penalty = settings.elastic_penalty * float(stages[:, NX + NU].sum()) if self.shape.elastic else 0.0
        # fatrop reports a number; CasADi's unified status is the readable word for it.
        status = str(
            stats["return_status"] if isinstance(stats.get("return_status"), str) else stats.get("unified_return_status", "unknown")
        )
        converged = bool(stats.get("success", False))
        if not kept.all():
            # A solution solves the whole problem only where the left-out obstacles' rows hold too
            # (from node 1: node 0 is the start).
            out = ~kept
            broken = int(
                (
                    obstacle_gaps(
                        scenario,
                        states[1:],
                        all_positions[out, 1:],
                        all_distances[:, out, 1:],
                        all_terminal[out],
                        all_terminal_distances[:, out],
                    )
                    < 0
                ).sum()
            )
            if converged and broken:
                converged = False
                status += f", but the solution breaks the rows of {broken} of the obstacles left out of its {n_obs} slots"
        return OcpSolution(
            converged=converged,
            return_status=status,
            iterations=int(stats.get("iter_count", -1)),
            cost=float(solution["f"]) - penalty,
            states=states,
            controls=stages[:, NX : NX + NU].copy(),
            time_s=elapsed,
        )

    def _wall_parameters(self, scenario: Scenario, settings: OcpSettings, guess: Guess) -> list[FloatArray]:
        """The slots' pieces, nearest to the guess, and the distances the discs keep from them."""
        if not self.shape.polygon_slots:
            return []
        walls = polygon_distances(scenario, node_times(scenario, self.shape.elements), settings)
        return [_slot_parameters(scenario, self.shape, guess.states, walls), walls.ravel(order="F")]

    def _solve_riccati(
        self,
        scenario: Scenario,
        settings: OcpSettings,
        guess: Guess,
        positions: FloatArray,
        distances: FloatArray,
        deadline: float | None,
        terminal_positions: FloatArray,
        terminal_distances: FloatArray,
    ) -> OcpSolution:
        n_obs = len(scenario.obstacles)
        # A replan's duals come from a solve that kept every obstacle's rows (see the end), as it does.
        pairs = n_obs * scenario.vehicle.discs
        screened = settings.screen_from is not None and pairs >= settings.screen_from and guess.duals is None
        # Which disc-obstacle pairs have rows at which node (nodes, discs, obstacles), and which
        # obstacles keep their terminal-safety rows.
        rows = np.ones((self.shape.elements + 1, scenario.vehicle.discs, n_obs), dtype=bool)
        terminal_kept = np.ones(n_obs, dtype=bool)
        if screened:
            window = math.ceil(SCREEN_WINDOW_S * self.shape.elements / scenario.horizon)
            rows = node_gaps(scenario, guess.states, positions, distances, window) < SCREEN_PAIR_FACTOR * settings.screen_margin
            terminal_kept = terminal_gaps(scenario, guess.states, terminal_positions, terminal_distances) < settings.screen_margin
        # Static pieces are always screened: most of a warehouse is far from any one plan.
        walls = polygon_distances(scenario, node_times(scenario, self.shape.elements), settings)
        kept_pieces = piece_gaps(scenario, guess.states, walls, settings.screen_margin) < settings.screen_margin
        states, controls, duals = guess.states, guess.controls, guess.duals
        iterations, elapsed = 0, 0.0

        def solve_from(states: FloatArray, controls: FloatArray, duals: tuple[SolverDuals, int] | None) -> OcpSolution:
            """One solve with the rows and pieces kept so far, counted in the totals."""
            nonlocal iterations, elapsed
            kept = rows.any(axis=(0, 1)) | terminal_kept
            node_rows = None if rows.all() and terminal_kept.all() else np.ascontiguousarray(rows[:, :, kept])
            solution = self._riccati_once(
                scenario, settings, states, controls, duals, positions[kept], distances[:, kept], deadline,
                terminal_positions[kept], terminal_distances[:, kept], np.flatnonzero(kept), kept_pieces, walls, node_rows,
            )  # fmt: skip
            iterations += solution.iterations
            elapsed += solution.time_s
            return solution

        for round_ in range(SCREEN_ROUNDS + 1 if screened or scenario.static else 1):
            if round_ == SCREEN_ROUNDS:
                rows[:] = True
                terminal_kept[:] = True
            solution = solve_from(states, controls, duals)
            # Rows and pieces left out that the solution breaks or nearly reaches join the next solve.
            margin = settings.screen_margin / 2
            joining, broken = False, False
            if not (rows.all() and terminal_kept.all()):
                gaps = node_gaps(scenario, solution.states, positions, distances)
                terminal = terminal_gaps(scenario, solution.states, terminal_positions, terminal_distances)
                joins, terminal_joins = (gaps < margin) & ~rows, (terminal < margin) & ~terminal_kept
                joining = bool(joins.any() or terminal_joins.any())
                # A plan through a joining obstacle is a poor start: the rows' penalty can keep it there.
                broken = bool((gaps[joins] < 0.0).any() or (terminal[terminal_joins] < 0.0).any())
                rows |= joins
                terminal_kept |= terminal_joins
            piece_gap = piece_gaps(scenario, solution.states, walls, margin)
            near_pieces = piece_gap < margin
            joining_pieces = near_pieces & ~kept_pieces
            joining = joining or bool(joining_pieces.any())
            broken = broken or bool((piece_gap[joining_pieces] < 0.0).any())
            if not joining or (deadline is not None and time.perf_counter() >= deadline):
                break
            kept_pieces |= near_pieces
            # A converged solution clear of what joins is near the next one, which starts from it and
            # from its multipliers (the joining rows' on the central path). Else the guess is better:
            # resumed from inside a joining piece or obstacle, the rows' penalty can keep it there.
            if solution.converged and not broken:
                states, controls = solution.states, solution.controls
                duals = None if solution.duals is None else (solution.duals, 0)
            else:
                states, controls, duals = guess.states, guess.controls, guess.duals
        return replace(
            solution,
            iterations=iterations,
            time_s=elapsed,
            # Only where every obstacle's rows were kept: a replan from these duals keeps them all.
            duals=solution.duals if rows.all() and terminal_kept.all() else None,
        )

    def _riccati_once(
        self,
        scenario: Scenario,
        settings: OcpSettings,
        states: FloatArray,
        controls: FloatArray,
        duals: tuple[SolverDuals, int] | None,
        positions: FloatArray,
        distances: FloatArray,
        deadline: float | None,
        terminal_positions: FloatArray,
        terminal_distances: FloatArray,
        obstacle_keys: npt.NDArray[np.int64],
        kept_pieces: npt.NDArray[np.bool_],
        walls: FloatArray,
        node_rows: npt.NDArray[np.bool_] | None,
    ) -> OcpSolution:
        vehicle, start, goal = scenario.vehicle, scenario.start, scenario.goal
        area = self._map_area(scenario, settings) if settings.keep_in_map else None
        piece_vertices, piece_counts = scenario.static.flat_vertices(kept_pieces)
        problem = Stage2Problem(
            step=scenario.horizon / self.shape.elements,
            wheelbase=vehicle.wheelbase,
            scheme=self.shape.scheme,
            substeps=self.shape.substeps,
            start=(start.x, start.y, start.theta, start.v, start.phi, start.a, start.omega),
            target=(goal.x, goal.y, goal.theta, goal.v, goal.phi),
            v_max=vehicle.v_max,
            phi_max=vehicle.phi_max,
            a_max=vehicle.a_max,
            omega_max=vehicle.omega_max,
            disc_offsets=list(vehicle.footprint()[0]),
            centre_offset=vehicle.centre_offset,
            map=area,
            map_slacked=self._map_slacked(scenario, settings),
            positions=positions.transpose(1, 0, 2),
            distances=distances.transpose(2, 0, 1),
            terminal_positions=terminal_positions.transpose(1, 0, 2),
            terminal_distances=terminal_distances.transpose(2, 0, 1),
            regularization=settings.regularization,
            slack_penalty=settings.elastic_penalty if self.shape.elastic else None,
            polygon_vertices=piece_vertices if piece_counts else None,
            polygon_counts=piece_counts,
            polygon_distances=walls.T if piece_counts else None,
            node_rows=node_rows,
            obstacle_keys=obstacle_keys.tolist(),
            polygon_keys=np.flatnonzero(kept_pieces).tolist(),
        )
        # A replan starts from the warm barrier; a solve resumed with rows that joined from the least
        # one, so that it carries on from the barrier its previous solve ended with (the solver starts
        # no lower) and the joining rows, on that central path, start with next to no pull.
        if self.shape.warm:
            mu_init = WARM_MU_INIT
        elif duals is not None:
            mu_init = self.shape.tolerance / 10.0
        else:
            mu_init = settings.barrier_init
        options = _riccati_options(self.shape.max_iterations, self.shape.tolerance, mu_init)
        started = time.perf_counter()
        limit = None if deadline is None else max(deadline - started, 0.0)
        solution = problem.solve(states, controls, options, time_limit_s=limit, warm=duals)
        elapsed = time.perf_counter() - started
        return OcpSolution(
            solution.status.solved,
            solution.status.value,
            solution.iterations,
            solution.cost,
            solution.states,
            solution.controls,
            elapsed,
            solution.duals,
        )

    def _row_bounds(self, scenario: Scenario, settings: OcpSettings) -> tuple[FloatArray, FloatArray]:
        lower, upper = self._lower_g.copy(), self._upper_g.copy()
        first = np.array(self._map_x_rows)
        x_min, x_max, y_min, y_max = self._map_area(scenario, settings) if settings.keep_in_map else (-INF, INF, -INF, INF)
        lower[first], lower[first + 1], lower[first + 2], lower[first + 3] = x_min, -INF, y_min, -INF
        upper[first], upper[first + 1], upper[first + 2], upper[first + 3] = INF, x_max, INF, y_max
        return lower, upper

    def _map_slacked(self, scenario: Scenario, settings: OcpSettings) -> bool:
        """Whether the elastic slack relaxes the map rows: where the start's G lies closer to the
        map's edge than the nodes keep, their first rows could not hold, though the vehicle may
        stand still or move in; elsewhere they are hard, so that the solver cannot trade the map
        for clearance."""
        if not (settings.keep_in_map and self.shape.elastic):
            return False
        x_min, x_max, y_min, y_max = self._map_area(scenario, settings)
        gx, gy = scenario.start.centre(scenario.vehicle.centre_offset)
        return not (x_min <= gx <= x_max and y_min <= gy <= y_max)

    def _map_area(self, scenario: Scenario, settings: OcpSettings) -> tuple[float, float, float, float]:
        """``x_min, x_max, y_min, y_max`` that G keeps to at the nodes, the map less the inset that
        keeps it inside between them; raises if the map leaves no room."""
        bounds, inset = scenario.map, map_inset(scenario, settings)
        if 2 * inset > min(bounds.x_max - bounds.x_min, bounds.y_max - bounds.y_min):
            raise InvalidInputError(
                f"map: the covering circle's centre must keep {inset:.3g} m from the map's edges at every node, "
                f"since it may turn while moving over an element of {scenario.horizon / self.shape.elements:.3g} s, "
                f"and the {bounds.x_max - bounds.x_min:g} m x {bounds.y_max - bounds.y_min:g} m map leaves no room; "
                "use more elements (OcpSettings.elements) or keep_in_map=False"
            )
        return bounds.x_min + inset, bounds.x_max - inset, bounds.y_min + inset, bounds.y_max - inset


# A screened solve keeps the rows of a disc-obstacle pair at a node where the obstacle comes
# within this many times ``screen_margin`` of what the rows require of the warm start's disc at
# the nodes up to ``SCREEN_WINDOW_S`` seconds before or after: the plan may run ahead of or behind
# the warm start along its path, and each pair that joins later costs a solve.
SCREEN_PAIR_FACTOR = 2.0
SCREEN_WINDOW_S = 5.0

# How often a screened Riccati solve resumes with the pairs its solution came near before it
# runs with every row.
SCREEN_ROUNDS = 3


def node_gaps(scenario: Scenario, states: FloatArray, positions: FloatArray, distances: FloatArray, window: int = 0) -> FloatArray:
    """Per node, disc and obstacle of ``positions`` (obstacles, nodes, 2), the distance of the disc
    centre of ``states`` from the obstacle less what its row requires (``distances``, discs x
    obstacles x nodes): shape (nodes, discs, obstacles). With ``window``, the least over the disc
    centres of the nodes up to that many before and after each node: a plan that keeps to the
    path of ``states`` but runs ahead or behind it by as many elements comes no nearer. The core
    measures them (``rust/src/stage2/screening.rs``)."""
    gaps: FloatArray = _core_node_gaps(*disc_centres(scenario, states), positions, distances, window)
    return gaps


def terminal_gaps(scenario: Scenario, states: FloatArray, terminal_positions: FloatArray, terminal_distances: FloatArray) -> FloatArray:
    """Per obstacle, the least over the discs and the terminal-safety samples (``terminal_positions``,
    obstacles x samples x 2, with ``terminal_distances``, discs x obstacles x samples) of the gap
    of the last node's disc centres; inf without samples."""
    if not terminal_positions.shape[1]:
        return np.full(len(terminal_positions), math.inf)
    offsets = scenario.vehicle.footprint()[0]
    x, y, theta = states[-1, :3]
    cx, cy = x + offsets * math.cos(theta), y + offsets * math.sin(theta)
    end = np.hypot(cx[:, None, None] - terminal_positions[None, ..., 0], cy[:, None, None] - terminal_positions[None, ..., 1])
    least: FloatArray = (end - terminal_distances).min(axis=(0, 2))
    return least


def obstacle_gaps(
    scenario: Scenario,
    states: FloatArray,
    positions: FloatArray,
    distances: FloatArray,
    terminal_positions: FloatArray,
    terminal_distances: FloatArray,
) -> FloatArray:
    """Per obstacle of ``positions`` (obstacles, nodes, 2), the least over the nodes and discs of
    :func:`node_gaps` and over the terminal-safety samples of :func:`terminal_gaps`."""
    gaps: FloatArray = np.minimum(
        node_gaps(scenario, states, positions, distances).min(axis=(0, 1), initial=math.inf),
        terminal_gaps(scenario, states, terminal_positions, terminal_distances),
    )
    return gaps


@functools.lru_cache(maxsize=64)
def _riccati_options(max_iterations: int, tolerance: float, mu_init: float) -> Stage2Options:
    return Stage2Options(max_iterations=max_iterations, tolerance=tolerance, mu_init=mu_init)


def _interleave(positions: FloatArray) -> FloatArray:
    """(obstacles, samples, 2) as the rows x_0, y_0, x_1, y_1, ... the parameters hold."""
    return positions.transpose(0, 2, 1).reshape(2 * positions.shape[0], positions.shape[1])


class _DeadlineStop(ca.Callback):
    """CasADi iteration callback: returns 1 (stop) once another iteration as long as the last one
    would end past ``deadline``, so that the solve stops before the deadline rather than one
    iteration (several ms at N_obs = 10) after it. :meth:`arm` sets it for a solve."""

    def __init__(self, n_variables: int, n_rows: int, n_parameters: int) -> None:
        ca.Callback.__init__(self)
        self.deadline = math.inf
        self._last: float | None = None
        self._sizes = {"x": n_variables, "lam_x": n_variables, "g": n_rows, "lam_g": n_rows, "f": 1, "lam_p": n_parameters}
        self.construct("deadline_stop", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, index: int) -> str:
        return str(ca.nlpsol_out(index))

    def get_name_out(self, index: int) -> str:
        return "stop"

    def get_sparsity_in(self, index: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes.get(ca.nlpsol_out(index), 0), 1)

    def arm(self, deadline: float | None) -> None:
        self.deadline = math.inf if deadline is None else deadline
        self._last = None

    def eval(self, arguments: Sequence[ca.DM]) -> list[int]:
        now = time.perf_counter()
        iteration = 0.0 if self._last is None else now - self._last
        self._last = now
        return [1 if now + iteration > self.deadline else 0]


def _solver_options(shape: ProblemShape, equality: list[bool]) -> dict[str, Any]:
    common: dict[str, Any] = {"expand": True, "print_time": False, "error_on_fail": False}
    if shape.solver == "ipopt":
        return common | {
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "max_iter": shape.max_iterations,
                "tol": shape.tolerance,
                "linear_solver": "mumps",
                # Fewer iterations and more solves converged than the monotone default.
                "mu_strategy": "adaptive",
                # MUMPS's work space over its estimate; IPOPT's 1000 % allocates and frees megabytes
                # per solve, which glibc's heap keeps. IPOPT raises it itself when MUMPS runs short.
                "mumps_mem_percent": 100,
            }
        }
    return common | {
        "structure_detection": "auto",
        "equality": equality,
        "fatrop": {
            "print_level": 0,
            "max_iter": shape.max_iterations,
            "tol": shape.tolerance,
            "mu_init": WARM_MU_INIT if shape.warm else FATROP_MU_INIT,
        },
    }
