"""Fleets: several AGVs in one map, planned in priority order, each verified against the others.

Prioritized planning (Erdmann and Lozano-Pérez): the vehicles are planned one after another, and
every planned trajectory enters the later vehicles' problems as moving obstacles, its footprint
discs sampled densely (:func:`footprint_obstacles`). A vehicle without a verified plan moves to
the front of the order and the round starts again (:data:`PRIORITY_RULE`); a vehicle planned in an
earlier round keeps its plan when that plan stays clear of every vehicle planned before it in the
new order. The fleet verifier checks every vehicle against every other one, the map and the
external obstacles in continuous time (:func:`verify_fleet`).

>>> from fsto.fleet import Fleet, FleetVehicle, plan_fleet
>>> from fsto import MapBounds, State
>>> fleet = Fleet(MapBounds(0, 40, 0, 10), 40.0,
...               (FleetVehicle(State(0, 3), State(40, 3)), FleetVehicle(State(40, 7, 3.14159), State(0, 7))))
>>> result = plan_fleet(fleet)
>>> result.status.value, result.order
('success', (0, 1))
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from fsto.errors import InvalidInputError, is_count, require, shown
from fsto.geometry import StaticGeometry
from fsto.model import MapBounds, Obstacle, Samples, Scenario, ScenarioError, State, Vehicle
from fsto.motion import disc_acceleration
from fsto.planner import Planner
from fsto.result import PlanResult, Trajectory
from fsto.verify import Verification, verify

# Seconds between the samples of a planned vehicle's discs as another's obstacles: the disc stays
# within its bow, ``|accel| step^2 / 8`` (under 2 mm here), of the chord between samples, which
# the obstacle's radius adds.
FOOTPRINT_STEP = 0.1
# The rule for a vehicle that fails: it moves to the front of the order, where no other vehicle
# is in its way, and the vehicles after it are planned (or keep their plans) anew.
PRIORITY_RULE = "a failed vehicle moves to the front"


@dataclass(frozen=True)
class FleetVehicle:
    """One AGV of a fleet: its start and goal, and its vehicle (Table I's by default)."""

    start: State
    goal: State
    vehicle: Vehicle = field(default_factory=Vehicle)


@dataclass(frozen=True)
class Fleet:
    """Vehicles sharing one map, horizon, static geometry and external moving ``obstacles``. A
    fleet of one is an ordinary scenario (:meth:`scenario`)."""

    map: MapBounds
    horizon: float
    vehicles: tuple[FleetVehicle, ...]
    obstacles: tuple[Obstacle, ...] = ()
    static: StaticGeometry = field(default_factory=StaticGeometry)

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "vehicles", tuple(self.vehicles))
        except TypeError:
            raise ScenarioError("vehicles", f"must be a sequence of fsto.fleet.FleetVehicle, got {shown(self.vehicles)}") from None
        if not self.vehicles:
            raise ScenarioError("vehicles", "needs at least one vehicle")
        for index, member in enumerate(self.vehicles):
            if not isinstance(member, FleetVehicle):
                raise ScenarioError(f"vehicles[{index}]", f"must be an fsto.fleet.FleetVehicle, got {shown(member)}")
            try:
                self.scenario(index)  # every check of a scenario, for this vehicle
            except ScenarioError as err:
                raise ScenarioError(f"vehicles[{index}].{err.path}" if err.path else f"vehicles[{index}]", err.message) from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Fleet:
        """Reads an ``fsto.fleet/1`` file (schema ``fleet.schema.json``); errors name the file
        and the field."""
        from fsto.scenario_file import load_fleet

        return load_fleet(path)

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
        """Writes the ``fsto.fleet/1`` file atomically; ``overwrite=False`` keeps an existing file."""
        from fsto.scenario_file import save_fleet

        save_fleet(self, path, overwrite=overwrite)

    def scenario(self, index: int, others: tuple[Obstacle, ...] = ()) -> Scenario:
        """Vehicle ``index``'s planning problem, with ``others`` (the other vehicles' footprints)
        among its obstacles after the external ones."""
        member = self.vehicles[index]
        return Scenario(self.map, self.horizon, member.start, member.goal, self.obstacles + others, member.vehicle, self.static)


class FleetStatus(str, Enum):
    """How a fleet plan ended."""

    #: Every vehicle has a verified trajectory, and every pair of them stays clear at every instant.
    SUCCESS = "success"
    #: Some vehicle has no verified trajectory after every order the rule tried.
    VEHICLE_FAILED = "vehicle_failed"
    #: The budget ran out before every vehicle was planned.
    DEADLINE = "deadline"


@dataclass(frozen=True)
class FleetResult:
    """One :class:`fsto.PlanResult` per vehicle (in the fleet's order, None for a vehicle never
    planned), the priority order of the last round, the rounds planned, the fleet verifier's
    reports (one per vehicle, against the map, the obstacles and every other vehicle), and the
    wall time."""

    status: FleetStatus
    results: tuple[PlanResult | None, ...]
    order: tuple[int, ...]
    rounds: int
    verifications: tuple[Verification | None, ...]
    time_s: float

    @property
    def success(self) -> bool:
        return self.status is FleetStatus.SUCCESS

    def pair_clearance(self) -> float | None:
        """The least certified clearance of any vehicle from the others and the obstacles."""
        figures = [v.certified_clearance for v in self.verifications if v is not None and v.certified_clearance is not None]
        return min(figures) if figures else None


def footprint_obstacles(vehicle: Vehicle, trajectory: Trajectory, step: float = FOOTPRINT_STEP) -> tuple[Obstacle, ...]:
    """The footprint discs of ``vehicle`` driving ``trajectory`` as moving obstacles: each disc's
    centre sampled every ``step`` seconds at most (every node among them), linear in between, its
    radius grown by the most the disc strays from those chords at the vehicle's bounds. After t_f
    each holds its last position, where the vehicle stands when its goal speed is 0."""
    nodes = trajectory.t
    spans = np.diff(nodes)
    # Every element cut into as many equal pieces as the longest needs.
    pieces = max(1, math.ceil(float(spans.max()) / step))
    times = np.append((nodes[:-1, None] + spans[:, None] * (np.arange(pieces) / pieces)[None, :]).ravel(), nodes[-1])
    states = trajectory.sample(times)
    offsets, radius = vehicle.footprint()
    steer = math.tan(vehicle.phi_max)
    bows = disc_acceleration(vehicle.v_max, steer, vehicle.a_max, vehicle.omega_max, offsets, vehicle.wheelbase) * step**2 / 8.0
    obstacles = []
    for offset, bow in zip(offsets, bows):
        x = states[:, 0] + offset * np.cos(states[:, 2])
        y = states[:, 1] + offset * np.sin(states[:, 2])
        obstacles.append(Obstacle(radius + float(bow), Samples(times, x, y)))
    return tuple(obstacles)


class _Footprints:
    """Each planned vehicle's footprint obstacles, computed once per plan."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self.known: dict[int, tuple[PlanResult, tuple[Obstacle, ...]]] = {}

    def of(self, results: dict[int, PlanResult], which: list[int]) -> tuple[Obstacle, ...]:
        found: list[Obstacle] = []
        for index in which:
            result = results[index]
            if index not in self.known or self.known[index][0] is not result:
                assert result.trajectory is not None
                self.known[index] = (result, footprint_obstacles(self.fleet.vehicles[index].vehicle, result.trajectory))
            found.extend(self.known[index][1])
        return tuple(found)


def _clear(fleet: Fleet, index: int, result: PlanResult, others: tuple[Obstacle, ...]) -> bool:
    trajectory = result.trajectory
    if trajectory is None or not result.verified:
        return False
    return verify(fleet.scenario(index, others), trajectory.t, trajectory.states, trajectory.controls).passed


def plan_fleet(
    fleet: Fleet, planner: Planner | None = None, *, max_rounds: int | None = None, budget_s: float | None = None
) -> FleetResult:
    """Plans every vehicle of ``fleet`` in priority order (the vehicles' order at first), each
    against the external obstacles and the vehicles before it. A vehicle without a verified plan
    moves to the front and the round starts again, up to ``max_rounds`` rounds (default: one per
    vehicle); vehicles whose earlier plan stays clear of those before them keep it. ``budget_s``
    bounds the whole fleet's wall time. Ends with :func:`verify_fleet`."""
    require(
        max_rounds is None or is_count(max_rounds, 1), "plan_fleet.max_rounds", f"must be None or an integer >= 1, got {shown(max_rounds)}"
    )
    require(
        budget_s is None or (isinstance(budget_s, (int, float)) and math.isfinite(budget_s) and budget_s > 0),
        "plan_fleet.budget_s",
        f"must be None or a finite number of seconds > 0, got {shown(budget_s)}",
    )
    began = time.perf_counter()
    planner = planner or Planner()
    count = len(fleet.vehicles)
    rounds_left = count if max_rounds is None else max_rounds
    order = list(range(count))
    results: dict[int, PlanResult] = {}
    footprints = _Footprints(fleet)
    rounds = 0
    status = FleetStatus.SUCCESS
    while True:
        rounds += 1
        failed = None
        planned: list[int] = []
        for index in order:
            others = footprints.of(results, planned)
            previous = results.get(index)
            if previous is None or not _clear(fleet, index, previous, others):
                left = None if budget_s is None else budget_s - (time.perf_counter() - began)
                if left is not None and left <= 0:
                    status = FleetStatus.DEADLINE
                    break
                results[index] = planner.plan(fleet.scenario(index, others), budget_s=left)
            if not results[index].verified:
                failed = index
                break
            planned.append(index)
        if status is FleetStatus.DEADLINE or failed is None:
            break
        if rounds >= rounds_left or order[0] == failed:
            # At the front nothing but the map and the external obstacles is in its way.
            status = FleetStatus.VEHICLE_FAILED
            break
        order.remove(failed)
        order.insert(0, failed)
    verifications = verify_fleet(fleet, tuple(results.get(i) for i in range(count)))
    if status is FleetStatus.SUCCESS and not all(v is not None and v.passed for v in verifications):
        status = FleetStatus.VEHICLE_FAILED
    return FleetResult(
        status, tuple(results.get(i) for i in range(count)), tuple(order), rounds, verifications, time.perf_counter() - began
    )


def verify_fleet(fleet: Fleet, results: tuple[PlanResult | None, ...]) -> tuple[Verification | None, ...]:
    """The verifier of each vehicle's trajectory against the map, the static geometry, the
    external obstacles and every other vehicle's footprint (:func:`footprint_obstacles`), in
    continuous time; None for a vehicle without a trajectory. Every pair is checked from both
    sides."""
    if len(results) != len(fleet.vehicles):
        raise InvalidInputError(f"results: needs one per vehicle ({len(fleet.vehicles)}), got {len(results)}")
    planned = [i for i, r in enumerate(results) if r is not None and r.trajectory is not None]
    footprints = {i: footprint_obstacles(fleet.vehicles[i].vehicle, results[i].trajectory) for i in planned}  # type: ignore[union-attr,arg-type]
    reports: list[Verification | None] = []
    for index, result in enumerate(results):
        if index not in footprints or result is None or result.trajectory is None:
            reports.append(None)
            continue
        others = tuple(obstacle for other in planned if other != index for obstacle in footprints[other])
        trajectory = result.trajectory
        reports.append(verify(fleet.scenario(index, others), trajectory.t, trajectory.states, trajectory.controls))
    return tuple(reports)


def independent(fleet: Fleet, planner: Planner | None = None) -> tuple[PlanResult, ...]:
    """The baseline: each vehicle planned alone, ignoring the others."""
    planner = planner or Planner()
    return tuple(planner.plan(fleet.scenario(i)) for i in range(len(fleet.vehicles)))


__all__ = [
    "PRIORITY_RULE",
    "Fleet",
    "FleetResult",
    "FleetStatus",
    "FleetVehicle",
    "footprint_obstacles",
    "independent",
    "plan_fleet",
    "verify_fleet",
]
