"""What a plan returns: an explicit status, per-stage reports, the trajectory and its verification.

Ordinary failure is a status; :meth:`PlanResult.raise_for_status` turns it into an exception for
callers who prefer one. Results round-trip through the ``fsto.result/2`` JSON document (and
``fsto.result/1``, whose trajectories are explicit-Euler nodes, still reads).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, fields
from enum import Enum
from pathlib import Path as Path_
from typing import Any

import numpy as np
import numpy.typing as npt

from fsto._core import SolverDuals
from fsto.errors import InvalidInputError, PlanningFailedError, shown
from fsto.model import FloatArray, State, arrays_equal
from fsto.motion import replay
from fsto.verify import Verification

FORMAT = "fsto.result/2"
# Results written before the trajectory described its motion: explicit-Euler nodes, no wheelbase.
FORMAT_1 = "fsto.result/1"


class PlanStatus(str, Enum):
    """How a plan ended (the CLI's exit codes follow it)."""

    #: A verified trajectory: a motion the vehicle can drive that keeps clear at every instant.
    SUCCESS = "success"
    #: Stage 1 found no rough path, or the start is blocked.
    SEARCH_FAILED = "search_failed"
    #: The optimal control problem did not converge.
    NLP_FAILED = "nlp_failed"
    #: Stage 2 converged, but the verifier rejects the trajectory.
    VERIFICATION_FAILED = "verification_failed"
    #: The time budget ran out.
    DEADLINE = "deadline"
    #: Proved before solving (:mod:`fsto.reach`): no plan can pass the verifier.
    INFEASIBLE = "infeasible"
    #: A verified trajectory, drivable and clear at every instant, that ends farther from the goal
    #: than ``PlannerSettings.goal_tolerance`` (only with that setting).
    GOAL_NOT_REACHED = "goal_not_reached"


class Stage1Status(str, Enum):
    """How Stage 1 ended."""

    FOUND = "found"
    NO_PATH = "no_path"
    EXPANSION_LIMIT = "expansion_limit"
    TIME_LIMIT = "time_limit"
    START_BLOCKED = "start_blocked"
    #: No search ran: the warm start came from the straight line or a given guess.
    SKIPPED = "skipped"


class Stage2Status(str, Enum):
    """How Stage 2 ended."""

    CONVERGED = "converged"
    NOT_CONVERGED = "not_converged"
    #: No solver ran: ``return_status`` says which requirement no motion from the start can meet.
    INFEASIBLE = "infeasible"
    #: No solver returned in time, and the plan went on without it.
    STALLED = "stalled"
    SKIPPED = "skipped"


def _frozen_array(values: object) -> FloatArray:
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Path:
    """Stage 1's rough path, one entry per grid time step, of the vehicle's ``point``: "centre"
    (the covering circle's centre G) or "rear_axle" (P)."""

    t: FloatArray
    x: FloatArray
    y: FloatArray
    point: str = "centre"

    def __post_init__(self) -> None:
        for name in ("t", "x", "y"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name)))

    def __eq__(self, other: object) -> bool:
        return arrays_equal(self, other, ("t", "x", "y", "point"))

    __hash__ = None  # type: ignore[assignment]


_ARRAYS = ("t", "x", "y", "theta", "v", "phi", "a", "omega")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A motion of the vehicle: the states ``x, y, theta, v, phi`` (P, the rear axle's midpoint,
    and the heading in radians) at the NE + 1 nodes ``t``, and the controls ``a[k]``,
    ``omega[k]`` held over ``[t_k, t_k+1)``; the last entry of each is the value at t_f fixed by the
    terminal condition (4).

    The motion is the kinematic bicycle of eq. (1a) with this ``wheelbase``, integrated from the
    first node under the held controls: :meth:`sample` gives it at any time. ``scheme`` and
    ``substeps`` say how the nodes were integrated: "rk4" with that many equal substeps per
    element, the paper's "euler" (whose nodes are not that motion), or "exact" for a motion
    integrated as :meth:`sample` does (the executed motion of a simulation). The verifier checks
    the nodes against the exact motion."""

    t: FloatArray
    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    phi: FloatArray
    a: FloatArray
    omega: FloatArray
    wheelbase: float | None = None
    scheme: str = "rk4"
    substeps: int = 1

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            object.__setattr__(self, name, _frozen_array(getattr(self, name)))
        if len({len(getattr(self, name)) for name in _ARRAYS}) != 1:
            raise ValueError("trajectory arrays must all have one entry per node")

    def __eq__(self, other: object) -> bool:
        return (
            arrays_equal(self, other, _ARRAYS)
            and isinstance(other, Trajectory)
            and (self.wheelbase, self.scheme, self.substeps) == (other.wheelbase, other.scheme, other.substeps)
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def states(self) -> FloatArray:
        """(nodes, 5): x, y, theta, v, phi."""
        return np.column_stack([self.x, self.y, self.theta, self.v, self.phi])

    def centre(self, centre_offset: float) -> tuple[FloatArray, FloatArray]:
        """x and y of the covering circle's centre G, ``centre_offset`` ahead of P."""
        return self.x + centre_offset * np.cos(self.theta), self.y + centre_offset * np.sin(self.theta)

    @property
    def controls(self) -> FloatArray:
        """(nodes - 1, 2): a, omega held over each element."""
        return np.column_stack([self.a[:-1], self.omega[:-1]])

    def sample(self, times: npt.ArrayLike) -> FloatArray:
        """The states ``x, y, theta, v, phi`` (len(times), 5) of the motion at ``times`` (s, within
        ``[t_0, t_f]``, in any order): the kinematic bicycle integrated from the first node with
        the controls held, to within about a nanometre. A tracking controller reads its reference
        here at any rate.

        >>> import fsto
        >>> from fsto.scenarios import paper_example
        >>> trajectory = fsto.plan(paper_example(seed=0)).trajectory
        >>> trajectory.sample([0.0, 10.25, 40.0]).shape
        (3, 5)
        """
        if self.wheelbase is None:
            raise InvalidInputError("this trajectory has no wheelbase (an fsto.result/1 document): its motion is not defined")
        asked = np.asarray(times, dtype=np.float64)
        flat = asked.ravel()
        t = self.t
        if not np.isfinite(flat).all() or (flat < t[0]).any() or (flat > t[-1]).any():
            raise InvalidInputError(f"times: must be finite and within [{t[0]:g}, {t[-1]:g}] s")
        samples = np.union1d(t, flat)
        motion = replay(t, self.states[0], self.controls, self.wheelbase, samples)
        states: FloatArray = motion[np.searchsorted(samples, flat)].reshape(*asked.shape, 5)
        return states


@dataclass(frozen=True)
class Stage1Report:
    """``status``: how Stage 1 ended (:class:`Stage1Status`).
    ``time_s`` is wall time, ``cpu_s`` the planning thread's CPU time. ``retries``: how many times
    the plan ran Stage 1 again, with a longer start wait (``PlannerSettings.retry_waits``), other
    moves (``PlannerSettings.retry_moves``) or for another discretization of Stage 2
    (``PlannerSettings.retry_elements``) or holding at the start (``PlannerSettings.retry_hold``),
    and counts the straight line's attempt (``PlannerSettings.retry_straight``), which keeps the
    failed search's report; the report, path and Stage 2 report are those of the last run. ``mode``: the occupancy test of
    the search that gave the path, "point" when the swept search found none
    (``SearchSettings.point_fallback``). ``hold``: the search did not check the wait at the start
    (``PlannerSettings.retry_hold``), so unlike other rough paths this one may run through an
    obstacle there."""

    status: Stage1Status
    time_s: float
    cpu_s: float = 0.0
    expanded: int = 0
    path: Path | None = None
    retries: int = 0
    mode: str = "swept"
    hold: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Stage1Status(self.status))


@dataclass(frozen=True)
class Stage2Report:
    """``status``: how Stage 2 ended (:class:`Stage2Status`); ``return_status`` is the solver's own
    word, or the proof of infeasibility.
    ``solver``, ``iterations`` and ``return_status`` are those of the last of ``attempts`` solves
    (the first solver, then its fallbacks until one converges); the times cover all of them.
    ``time_s`` covers the whole stage (warm start, parameters, solve); ``build_time_s`` is the part
    spent building the solver, non-zero only on a planner's first plan of a problem shape.
    ``elements``: NE of the discretization the solves ran on (``PlannerSettings.retry_elements``
    may change it from ``OcpSettings.elements``); 0 when no Stage 2 was set up. ``init``: the warm
    start of the last solves: "search" (Stage 1's rough path), "straight" (the straight line) or
    "warm" (the given guess)."""

    status: Stage2Status
    time_s: float
    solver: str
    init: str
    iterations: int = 0
    cost: float | None = None
    return_status: str = ""
    solve_time_s: float = 0.0
    build_time_s: float = 0.0
    cpu_s: float = 0.0
    attempts: int = 0
    elements: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Stage2Status(self.status))


@dataclass(frozen=True)
class GoalReport:
    """Where the trajectory ends at t_f, against the goal. ``distance`` (m): the rear axle P's from
    the goal's (x, y), which the terminal cost pulls it towards; ``centre_distance`` (m): the body's
    centre G's from the goal pose's; ``heading_error`` (rad, within [-pi, pi]) and ``speed`` (m/s)
    at t_f. ``tolerance``: ``PlannerSettings.goal_tolerance`` (None: not asked for), and
    ``reached``: ``distance`` within it (None without a tolerance)."""

    distance: float
    centre_distance: float
    heading_error: float
    speed: float
    tolerance: float | None = None

    @property
    def reached(self) -> bool | None:
        return None if self.tolerance is None else self.distance <= self.tolerance

    @classmethod
    def of(cls, trajectory: Trajectory, goal: State, centre_offset: float, tolerance: float | None) -> GoalReport:
        x, y, theta = float(trajectory.x[-1]), float(trajectory.y[-1]), float(trajectory.theta[-1])
        gx, gy = State(x, y, theta).centre(centre_offset)
        goal_gx, goal_gy = goal.centre(centre_offset)
        return cls(
            distance=math.hypot(x - goal.x, y - goal.y),
            centre_distance=math.hypot(gx - goal_gx, gy - goal_gy),
            heading_error=math.remainder(theta - goal.theta, math.tau),
            speed=float(trajectory.v[-1]),
            tolerance=tolerance,
        )

    def to_dict(self) -> dict[str, Any]:
        return {**{f.name: getattr(self, f.name) for f in fields(self)}, "reached": self.reached}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GoalReport:
        return cls(**{f.name: data[f.name] for f in fields(cls)})


@dataclass(frozen=True)
class PlanResult:
    """``goal``: where the trajectory ends against the goal (None without a trajectory).
    ``duals``: the Riccati solver's slacks and multipliers at the trajectory, which a replan
    shifted in time starts from (:class:`fsto.ocp.Guess`); not part of the JSON form."""

    status: PlanStatus
    stage1: Stage1Report
    stage2: Stage2Report
    trajectory: Trajectory | None = None
    verification: Verification | None = None
    time_s: float = 0.0
    cpu_s: float = 0.0
    goal: GoalReport | None = None
    duals: SolverDuals | None = field(default=None, compare=False, repr=False)

    @property
    def success(self) -> bool:
        return self.status is PlanStatus.SUCCESS

    @property
    def verified(self) -> bool:
        """The trajectory is a verified motion, whether or not it reaches the goal."""
        return self.status in (PlanStatus.SUCCESS, PlanStatus.GOAL_NOT_REACHED)

    @property
    def reached_goal(self) -> bool | None:
        """Whether the trajectory ends within ``PlannerSettings.goal_tolerance`` of the goal
        (None without a tolerance or a trajectory)."""
        return None if self.goal is None else self.goal.reached

    def raise_for_status(self) -> PlanResult:
        """Returns ``self`` on success, raises :class:`fsto.PlanningFailedError` otherwise."""
        if not self.success:
            raise PlanningFailedError(self.status.value, self.summary(), self)
        return self

    def summary(self) -> str:
        parts = [f"{self.status.value}", f"stage 1 {self.stage1.status.value} in {self.stage1.time_s * 1e3:.2f} ms"]
        parts.append(
            f"stage 2 {self.stage2.status.value} ({self.stage2.return_status or '-'}) after {self.stage2.iterations} iterations "
            f"in {self.stage2.time_s * 1e3:.1f} ms" + (" from the straight line" if self.stage2.init == "straight" else "")
        )
        if self.verification is not None and self.verification.failures:
            parts.append("verifier rejects: " + ", ".join(self.verification.failures))
        return "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        stage1: dict[str, Any] = {f.name: getattr(self.stage1, f.name) for f in fields(Stage1Report) if f.name != "path"}
        if self.stage1.path is not None:
            path = self.stage1.path
            stage1["path"] = {"point": path.point, "t": path.t.tolist(), "x": path.x.tolist(), "y": path.y.tolist()}
        stage2 = {f.name: getattr(self.stage2, f.name) for f in fields(Stage2Report)}
        data: dict[str, Any] = {
            "format": FORMAT,
            "status": self.status.value,
            "success": self.success,
            "time_s": self.time_s,
            "cpu_s": self.cpu_s,
            "stage1": stage1,
            "stage2": stage2,
            "trajectory": None,
            "verification": None if self.verification is None else self.verification.to_dict(),
            "goal": None if self.goal is None else self.goal.to_dict(),
        }
        if self.trajectory is not None:
            data["trajectory"] = self.trajectory_dict(self.trajectory)
        return data

    @staticmethod
    def trajectory_dict(trajectory: Trajectory) -> dict[str, Any]:
        data: dict[str, Any] = {name: getattr(trajectory, name).tolist() for name in _ARRAYS}
        data["motion"] = {
            "model": "kinematic_bicycle",
            "wheelbase": trajectory.wheelbase,
            "controls": "held",
            "scheme": trajectory.scheme,
            "substeps": trajectory.substeps,
        }
        return data

    @staticmethod
    def trajectory_from_dict(data: dict[str, Any]) -> Trajectory:
        values = dict(data)
        motion = values.pop("motion", None)
        if motion is None:
            return Trajectory(**values, scheme="euler")
        return Trajectory(**values, wheelbase=motion["wheelbase"], scheme=motion["scheme"], substeps=motion["substeps"])

    def to_json(self, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlanResult:
        if data.get("format") not in (FORMAT, FORMAT_1):
            raise ValueError(f"format must be {FORMAT!r} (or {FORMAT_1!r}), got {shown(data.get('format'))}")
        stage1 = dict(data["stage1"])
        path = stage1.pop("path", None)
        stage2 = dict(data["stage2"])
        trajectory = data.get("trajectory")
        verification = data.get("verification")
        goal = data.get("goal")
        return cls(
            status=PlanStatus(data["status"]),
            stage1=Stage1Report(**stage1, path=None if path is None else Path(**path)),
            stage2=Stage2Report(**stage2),
            trajectory=None if trajectory is None else cls.trajectory_from_dict(trajectory),
            verification=None if verification is None else Verification.from_dict(verification),
            time_s=data["time_s"],
            cpu_s=data["cpu_s"],
            goal=None if goal is None else GoalReport.from_dict(goal),
        )

    @classmethod
    def from_json(cls, text: str) -> PlanResult:
        return cls.from_dict(json.loads(text))

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
        """Writes the fsto.result/2 file atomically; ``overwrite=False`` keeps an existing file."""
        from fsto import output

        output.write_text(path, self.to_json(indent=1) + "\n", overwrite=overwrite)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PlanResult:
        """Reads a result file; any problem with it raises :class:`fsto.InvalidInputError` naming it."""
        try:
            return cls.from_json(Path_(path).read_text())
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, RecursionError) as err:
            raise InvalidInputError(f"{os.fspath(path)}: not a readable {FORMAT} document ({err})") from None
