"""Receding-horizon replanning in closed loop (the paper's Section V.C remedy).

Every ``period`` seconds the vehicle replans from the state it has reached, over a horizon as long
as the scenario's that slides forward with the clock, and then executes the first ``period``
seconds of the plan while the obstacles follow their true trajectories. Replans start from the
previous plan shifted by one period (:meth:`fsto.Planner.plan` with ``warm_start``) and fall back
to the full pipeline when that does not end verified.

A cycle without a verified plan keeps executing the last verified plan while it lasts, and then
brakes at ``a_max`` with the steering held. The closed loop counts as safe only when the executed
motion keeps a certified clearance >= 0 from the obstacles' *true* motion in continuous time.

A run given a ``record`` file writes each cycle, with its plan, to that file as the cycle ends and
keeps only the cycle's summary in memory, so that a long run's memory is its executed motion.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from fsto import output
from fsto._core import SolverDuals
from fsto.errors import LARGEST, SMALLEST, FstoError, InvalidInputError, is_count, is_number, require, shown
from fsto.model import FloatArray, Obstacle, Scenario, Shifted, State
from fsto.motion import replay
from fsto.ocp import Guess
from fsto.planner import Planner, PlannerSettings
from fsto.result import PlanResult, Trajectory
from fsto.verify import certified_clearance

if TYPE_CHECKING:
    from fsto.fleet import Fleet

FORMAT = "fsto.simulation/2"
# Simulations written before the executed trajectory described its motion.
FORMAT_1 = "fsto.simulation/1"


@dataclass(frozen=True)
class PredictionNoise:
    """How the predictions handed to the planner err: in each cycle each obstacle's predicted path
    is its true path plus ``drift * tau``, with ``tau`` the look-ahead from the cycle's start and
    ``drift`` drawn for that cycle and obstacle from a normal distribution of ``speed_sigma`` m/s
    per axis (numpy's ``default_rng(seed)``). Zero: the planner knows the future exactly."""

    speed_sigma: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        require(
            is_number(self.speed_sigma) and 0 <= self.speed_sigma <= LARGEST,
            "PredictionNoise.speed_sigma",
            f"must be a number of m/s from 0 to {LARGEST:g}, got {shown(self.speed_sigma)}",
        )
        require(is_count(self.seed, 0), "PredictionNoise.seed", f"must be an integer >= 0, got {shown(self.seed)}")


# The most cycles a run keeps in memory with their plans (about 1 MB each at Table II's size).
MAX_CYCLES = 10_000
# The most cycles a run that streams its plans to a record file makes (summaries of about 0.2 kB
# and the executed motion stay in memory).
MAX_STREAMED_CYCLES = 1_000_000


@dataclass(frozen=True)
class ReplanSettings:
    """``period``: seconds executed between replans, a whole number of NLP elements.
    ``duration``: seconds simulated, rounded up to whole periods (default: the scenario's horizon),
    at most ``MAX_CYCLES`` periods, or ``MAX_STREAMED_CYCLES`` when the run streams to a record.
    ``budget_s``: each replan's time budget (:meth:`fsto.Planner.plan`), none by default."""

    period: float = 1.0
    duration: float | None = None
    noise: PredictionNoise = field(default_factory=PredictionNoise)
    budget_s: float | None = None

    def __post_init__(self) -> None:
        require(
            is_number(self.period) and SMALLEST <= self.period <= LARGEST,
            "ReplanSettings.period",
            f"must be a number of seconds from {SMALLEST:g} to {LARGEST:g}, got {shown(self.period)}",
        )
        for name in ("duration", "budget_s"):
            value = getattr(self, name)
            require(
                value is None or (is_number(value) and SMALLEST <= value <= LARGEST),
                f"ReplanSettings.{name}",
                f"must be None or a number of seconds from {SMALLEST:g} to {LARGEST:g}, got {shown(value)}",
            )
        require(isinstance(self.noise, PredictionNoise), "ReplanSettings.noise", f"must be a PredictionNoise, got {shown(self.noise)}")


@dataclass(frozen=True, slots=True)
class Cycle:
    """One replan: when, how the plan went, what the vehicle executed after it ("plan", "previous"
    for the rest of the last verified plan, "brake"), and the plan itself (in the cycle's clock,
    which starts at ``time``; None when the run streamed it to its record file)."""

    time: float
    status: str
    warm: bool
    executed: str
    plan_time_s: float
    iterations: int
    plan: PlanResult | None
    error: str = ""


@dataclass(frozen=True)
class Simulation:
    """A closed-loop run: every cycle, the executed motion (a trajectory on the scenario's clock),
    and its certified least clearance from the obstacles' true motion."""

    cycles: tuple[Cycle, ...]
    executed: Trajectory
    certified_clearance: float | None

    @property
    def safe(self) -> bool:
        return self.certified_clearance is None or self.certified_clearance >= 0.0

    def warm_solve_times(self) -> FloatArray:
        """Wall seconds of the replans that ended verified from the shifted previous plan."""
        return np.array([c.plan_time_s for c in self.cycles if c.warm], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "cycles": [_cycle_dict(c) for c in self.cycles], **self._outcome_dict()}

    def _outcome_dict(self) -> dict[str, Any]:
        return {"executed": PlanResult.trajectory_dict(self.executed), "safe": self.safe, "certified_clearance": self.certified_clearance}

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
        """Writes the fsto.simulation/2 file atomically; ``overwrite=False`` keeps an existing file."""

        def write(temporary: Path) -> None:
            with open(temporary, "w", encoding="utf-8") as file:
                record = _Record(file)
                for cycle in self.cycles:
                    record.cycle(cycle)
                record.finish(self)

        output.write_with(path, write, overwrite=overwrite)

    @staticmethod
    def load_executed(path: str | os.PathLike[str]) -> Trajectory:
        """The executed trajectory of a saved simulation (for ``fsto show``)."""
        try:
            data = json.loads(Path(path).read_text())
            if data.get("format") not in (FORMAT, FORMAT_1):
                raise ValueError(f"format must be {FORMAT!r} (or {FORMAT_1!r}), got {shown(data.get('format'))}")
            return PlanResult.trajectory_from_dict(data["executed"])
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as err:
            raise InvalidInputError(f"{os.fspath(path)}: not a readable {FORMAT} document ({err})") from None


def _cycle_dict(cycle: Cycle) -> dict[str, Any]:
    return {
        "time": cycle.time,
        "status": cycle.status,
        "warm": cycle.warm,
        "executed": cycle.executed,
        "plan_time_s": cycle.plan_time_s,
        "iterations": cycle.iterations,
        "error": cycle.error,
        "plan": None if cycle.plan is None else cycle.plan.to_dict(),
    }


class _Record:
    """Writes an fsto.simulation/2 document one cycle at a time: the cycles first, then the
    executed motion and its safety, which are known only at the end."""

    def __init__(self, file: TextIO) -> None:
        self.file = file
        self.file.write(f'{{"format": {json.dumps(FORMAT)}, "cycles": [')
        self.cycles = 0

    def cycle(self, cycle: Cycle) -> None:
        self.file.write(("," if self.cycles else "") + "\n" + json.dumps(_cycle_dict(cycle), allow_nan=False))
        self.cycles += 1

    def finish(self, simulation: Simulation) -> None:
        outcome = json.dumps(simulation._outcome_dict(), allow_nan=False)
        self.file.write("\n], " + outcome[1:] + "\n")


class Replanner:
    """Runs scenarios in closed loop with one :class:`fsto.Planner`, whose solvers every cycle
    reuses. Its plans keep the settings' NE, by whose elements the cycles advance: the planner
    runs without ``PlannerSettings.retry_elements``.

    >>> from fsto import Replanner, ReplanSettings
    >>> from fsto.scenarios import paper_example
    >>> run = Replanner(replan=ReplanSettings(period=2.0, duration=10.0)).run(paper_example(seed=0))
    >>> run.safe, len(run.cycles), float(run.executed.t[-1])
    (True, 5, 10.0)
    """

    def __init__(self, settings: PlannerSettings | None = None, replan: ReplanSettings | None = None) -> None:
        self.planner = Planner(replace(settings or PlannerSettings(), retry_elements=()))
        self.replan = replan or ReplanSettings()

    def run(
        self,
        scenario: Scenario,
        *,
        record: str | os.PathLike[str] | None = None,
        overwrite: bool = True,
        progress: Callable[[int, int], None] | None = None,
    ) -> Simulation:
        """Runs ``scenario`` in closed loop. With ``record``, every cycle and its plan go to that
        fsto.simulation/2 file as the run goes (written atomically when it ends; ``overwrite=False``
        keeps an existing file) and the returned cycles hold no plans. ``progress(done, total)``
        is called after every cycle."""
        steps, cycles_count = self.cycles(scenario, streamed=record is not None)
        if record is None:
            return self._run(scenario, steps, cycles_count, None, progress)
        output.check_target(record, overwrite=overwrite)
        runs: list[Simulation] = []

        def write(temporary: Path) -> None:
            with open(temporary, "w", encoding="utf-8") as file:
                runs.append(self._run(scenario, steps, cycles_count, _Record(file), progress))

        output.write_with(record, write, overwrite=overwrite)
        return runs[0]

    def cycles(self, scenario: Scenario, streamed: bool = False) -> tuple[int, int]:
        """The elements per period and the periods a run of ``scenario`` makes; raises when the
        period does not fit the elements or the run is too long."""
        settings = self.replan
        elements = self.planner.elements_for(scenario)
        h = scenario.horizon / elements
        steps = round(settings.period / h)
        if steps < 1 or abs(steps * h - settings.period) > 1e-9 * max(1.0, settings.period):
            raise InvalidInputError(
                f"period {settings.period:g} s must be a whole number of NLP elements of {h:g} s "
                f"(horizon {scenario.horizon:g} s / NE = {elements})"
            )
        if steps > elements:
            raise InvalidInputError(
                f"ReplanSettings.period: {settings.period:g} s is longer than the horizon of {scenario.horizon:g} s a plan covers"
            )
        duration = settings.duration if settings.duration is not None else scenario.horizon
        cycles_count = math.ceil(duration / settings.period - 1e-9)
        limit = MAX_STREAMED_CYCLES if streamed else MAX_CYCLES
        if cycles_count > limit:
            kept = "streams;"
            if not streamed:
                kept = "keeps in memory; give it a record file (fsto simulate --output DIR) to stream its plans, or"
            raise InvalidInputError(
                f"ReplanSettings.duration: {duration:g} s of {settings.period:g} s periods is {cycles_count} cycles, more than the "
                f"{limit} a run {kept} simulate in shorter runs or with a longer period"
            )
        return steps, cycles_count

    def _run(
        self, scenario: Scenario, steps: int, cycles_count: int, record: _Record | None, progress: Callable[[int, int], None] | None
    ) -> Simulation:
        return _closed_loop(self.planner, self.replan, (scenario,), (0,), steps, cycles_count, record, progress)[0]


class FleetReplanner:
    """Runs a fleet in closed loop (:mod:`fsto.fleet`): every period each vehicle replans in priority
    order from where it is, warm from its previous plan, against the external obstacles' new
    predictions and the plans the vehicles before it have just made, and then every vehicle
    executes its period. Each vehicle's run is certified against the external obstacles' true
    motion and every other vehicle's executed motion in continuous time.

    >>> from fsto import MapBounds, ReplanSettings, State
    >>> from fsto.fleet import Fleet, FleetVehicle
    >>> from fsto.replan import FleetReplanner
    >>> fleet = Fleet(MapBounds(0, 40, 0, 10), 40.0,
    ...               (FleetVehicle(State(0, 5), State(40, 5)), FleetVehicle(State(40, 5, 3.14159), State(0, 5))))
    >>> run = FleetReplanner(replan=ReplanSettings(period=4.0, duration=20.0)).run(fleet)
    >>> run.safe, [len(r.cycles) for r in run.runs]
    (True, [5, 5])
    """

    def __init__(self, settings: PlannerSettings | None = None, replan: ReplanSettings | None = None) -> None:
        self.single = Replanner(settings, replan)

    def run(
        self, fleet: Fleet, order: tuple[int, ...] | None = None, *, progress: Callable[[int, int], None] | None = None
    ) -> FleetSimulation:
        """Runs ``fleet`` in closed loop with the vehicles in priority ``order`` (default: the
        plan order :func:`fsto.fleet.plan_fleet` ends with)."""
        from fsto.fleet import plan_fleet

        single = self.single
        scenarios = tuple(fleet.scenario(i) for i in range(len(fleet.vehicles)))
        if order is None:
            order = plan_fleet(fleet, single.planner).order
        require(
            sorted(order) == list(range(len(scenarios))), "FleetReplanner.run.order", f"must order every vehicle once, got {shown(order)}"
        )
        steps, cycles_count = single.cycles(scenarios[0])
        runs = _closed_loop(single.planner, single.replan, scenarios, tuple(order), steps, cycles_count, None, progress)
        return FleetSimulation(runs, tuple(order))


@dataclass(frozen=True)
class FleetSimulation:
    """A fleet's closed-loop run: one :class:`Simulation` per vehicle (its clearance certified
    against the external obstacles and every other vehicle), and the priority order."""

    runs: tuple[Simulation, ...]
    order: tuple[int, ...]

    @property
    def safe(self) -> bool:
        return all(run.safe for run in self.runs)


class _Driver:
    """One vehicle in closed loop: where it is, the control it applies next, its last verified plan
    (the cycle it was made in, its trajectory and its solver's duals) and what it has executed."""

    def __init__(self, scenario: Scenario, steps: int, cycles_count: int) -> None:
        self.scenario = scenario
        self.state = np.array([scenario.start.x, scenario.start.y, scenario.start.theta, scenario.start.v, scenario.start.phi])
        self.control = np.array([scenario.start.a, scenario.start.omega])
        # The executed motion, allocated once: its size is known from the start.
        self.states = np.empty((cycles_count * steps + 1, 5))
        self.controls = np.empty((cycles_count * steps, 2))
        self.states[0] = self.state
        self.last_plan: tuple[int, Trajectory, SolverDuals | None] | None = None
        self.clearance = math.inf
        self.cycles: list[Cycle] = []
        self.piece: FloatArray = np.empty((0, 2))
        self.ahead: Trajectory | None = None

    def replan(self, planner: Planner, world: Scenario, cycle: int, steps: int, budget_s: float | None) -> tuple[PlanResult | None, str]:
        guess = (
            None if self.last_plan is None else _shifted_guess(self.last_plan[1], self.last_plan[2], steps * (cycle - self.last_plan[0]))
        )
        try:
            return planner.plan(world, budget_s=budget_s, warm_start=guess), ""
        except FstoError as err:
            return None, str(err)

    def choose(self, result: PlanResult | None, cycle: int, steps: int, elements: int, h: float) -> str:
        """What the vehicle executes this period ("plan", "previous", "brake"): sets the period's
        controls, the control after it, and the motion it intends from now on (for the vehicles
        after it)."""
        if result is not None and result.verified and result.trajectory is not None:
            self.last_plan, executed = (cycle, result.trajectory, result.duals), "plan"
        elif self.last_plan is not None and steps * (cycle - self.last_plan[0] + 1) <= elements:
            executed = "previous"
        else:
            self.last_plan, executed = None, "brake"
        wheelbase = self.scenario.vehicle.wheelbase
        if self.last_plan is not None:
            offset = steps * (cycle - self.last_plan[0])
            plan_controls = self.last_plan[1].controls
            self.piece = plan_controls[offset : offset + steps]
            # The next plan starts with the control this one applies next.
            self.control = plan_controls[offset + steps] if offset + steps < elements else np.zeros(2)
            shifted = _shifted_guess(self.last_plan[1], None, offset)
            ahead_controls = shifted.controls
        else:
            self.piece = _brake(self.scenario, self.state, h, steps)
            self.control = np.zeros(2)
            ahead_controls = _brake(self.scenario, self.state, h, elements)
        t = np.arange(elements + 1, dtype=np.float64) * h
        states = replay(t, self.state, ahead_controls, wheelbase, t)
        end = np.vstack([ahead_controls, [0.0, 0.0]])
        x, y, theta, v, phi = states.T
        self.ahead = Trajectory(t, x, y, theta, v, phi, end[:, 0], end[:, 1], wheelbase=wheelbase, scheme="exact", substeps=0)
        return executed

    def executed_piece(self, now: float, nodes: FloatArray) -> Trajectory:
        """This period's motion on the scenario's clock."""
        wheelbase = self.scenario.vehicle.wheelbase
        states = replay(nodes, self.state, self.piece, wheelbase, nodes)
        end = np.vstack([self.piece, [0.0, 0.0]])
        x, y, theta, v, phi = states.T
        return Trajectory(now + nodes, x, y, theta, v, phi, end[:, 0], end[:, 1], wheelbase=wheelbase, scheme="exact", substeps=0)

    def advance(self, cycle: int, steps: int, nodes: FloatArray) -> None:
        piece_states = replay(nodes, self.state, self.piece, self.scenario.vehicle.wheelbase, nodes)[1:]
        self.states[cycle * steps + 1 : (cycle + 1) * steps + 1] = piece_states
        self.controls[cycle * steps : (cycle + 1) * steps] = self.piece
        self.state = piece_states[-1]

    def simulation(self, h: float, certified: bool) -> Simulation:
        t: FloatArray = np.arange(len(self.states), dtype=np.float64) * h
        end = np.vstack([self.controls, [0.0, 0.0]])
        x, y, theta, v, phi = self.states.T
        wheelbase = self.scenario.vehicle.wheelbase
        trajectory = Trajectory(t, x, y, theta, v, phi, end[:, 0], end[:, 1], wheelbase=wheelbase, scheme="exact", substeps=0)
        return Simulation(tuple(self.cycles), trajectory, self.clearance if certified else None)


def _closed_loop(
    planner: Planner,
    settings: ReplanSettings,
    scenarios: tuple[Scenario, ...],
    order: tuple[int, ...],
    steps: int,
    cycles_count: int,
    record: _Record | None,
    progress: Callable[[int, int], None] | None,
) -> tuple[Simulation, ...]:
    """The closed loop of one vehicle or of a fleet (``scenarios``, one per vehicle, with the
    external obstacles alone), the vehicles replanning in ``order``. ``record`` streams the first
    vehicle's cycles."""
    from fsto.fleet import footprint_obstacles

    external = scenarios[0]
    elements = planner.elements_for(external)
    h = external.horizon / elements
    rng = np.random.default_rng(settings.noise.seed)
    planner = planner.planner_for(external)
    for discs in sorted({scenario.vehicle.discs for scenario in scenarios}):
        planner.prepare([len(external.obstacles)], discs, warm=True)
    drivers = [_Driver(scenario, steps, cycles_count) for scenario in scenarios]
    nodes = np.arange(steps + 1, dtype=np.float64) * h
    for cycle in range(cycles_count):
        now = cycle * settings.period
        drift = rng.normal(0.0, settings.noise.speed_sigma, size=(len(external.obstacles), 2))
        outcomes: dict[int, tuple[PlanResult | None, str, str]] = {}
        before: list[Obstacle] = []
        for index in order:
            driver = drivers[index]
            world = _cycle_scenario(driver.scenario, now, driver.state, driver.control, drift)
            world = replace(world, obstacles=world.obstacles + tuple(before))
            result, error = driver.replan(planner, world, cycle, steps, settings.budget_s)
            executed = driver.choose(result, cycle, steps, elements, h)
            assert driver.ahead is not None
            before.extend(footprint_obstacles(driver.scenario.vehicle, driver.ahead))
            outcomes[index] = (result, error, executed)
        # Each vehicle makes the motion of the controls it executes, from where it is, and each
        # period's motion is certified on its own against the obstacles' true motion and the
        # other vehicles' executed motion: the least of those bounds bounds the run.
        pieces = [driver.executed_piece(now, nodes) for driver in drivers]
        for index, driver in enumerate(drivers):
            others = tuple(
                o for j, piece in enumerate(pieces) if j != index for o in footprint_obstacles(drivers[j].scenario.vehicle, piece)
            )
            truth = replace(driver.scenario, obstacles=driver.scenario.obstacles + others)
            if truth.obstacles or truth.static:
                driver.clearance = min(driver.clearance, certified_clearance(truth, now + nodes, driver.state, driver.piece))
            result, error, executed = outcomes[index]
            summary = Cycle(
                now,
                "error" if result is None else result.status.value,
                result is not None and result.verified and result.stage2.init == "warm",
                executed,
                0.0 if result is None else result.time_s,
                0 if result is None else result.stage2.iterations,
                result,
                error,
            )
            if record is not None and index == 0:
                record.cycle(summary)
                summary = replace(summary, plan=None)
            driver.cycles.append(summary)
        for driver in drivers:
            driver.advance(cycle, steps, nodes)
        if progress is not None:
            progress(cycle + 1, cycles_count)
    certified = bool(external.obstacles or external.static) or len(drivers) > 1
    simulations = tuple(driver.simulation(h, certified) for driver in drivers)
    if record is not None:
        record.finish(simulations[0])
    return simulations


def _cycle_scenario(scenario: Scenario, now: float, state: FloatArray, control: FloatArray, drift: FloatArray) -> Scenario:
    """The problem a replan at ``now`` solves: from the reached state, the same goal, the
    horizon's length ahead, with the obstacles as predicted on a clock started at ``now``."""
    vehicle = scenario.vehicle
    # A verified plan keeps the bounds to the verifier's tolerance; the scenario wants them exactly.
    v = float(np.clip(state[3], -vehicle.v_max, vehicle.v_max))
    phi = float(np.clip(state[4], -vehicle.phi_max, vehicle.phi_max))
    a = float(np.clip(control[0], -vehicle.a_max, vehicle.a_max))
    omega = float(np.clip(control[1], -vehicle.omega_max, vehicle.omega_max))
    start = State(float(state[0]), float(state[1]), float(state[2]), v, phi, a, omega)
    obstacles = tuple(Obstacle(o.radius, Shifted(o.trajectory, now, (float(d[0]), float(d[1])))) for o, d in zip(scenario.obstacles, drift))
    return replace(scenario, start=start, obstacles=obstacles)


def _shifted_guess(trajectory: Trajectory, duals: SolverDuals | None, steps: int) -> Guess:
    """The previous plan ``steps`` elements on, its last state held for the elements it lacks,
    with its solver's duals shifted alike."""
    states, controls = trajectory.states, trajectory.controls
    pad = min(steps, len(controls))
    states = np.vstack([states[pad:], np.repeat(states[-1:], pad, axis=0)])
    states[len(states) - pad :, 3] = 0.0  # held means standing still
    controls = np.vstack([controls[pad:], np.zeros((pad, 2))])
    return Guess(states, controls, None if duals is None else (duals, steps))


def _brake(scenario: Scenario, state: FloatArray, h: float, steps: int) -> FloatArray:
    """The controls of ``steps`` elements of braking at up to ``a_max`` with the steering held."""
    vehicle = scenario.vehicle
    controls, v = [], float(state[3])
    for _ in range(steps):
        a = -math.copysign(min(vehicle.a_max, abs(v) / h), v)
        controls.append([a, 0.0])
        v += h * a
    return np.array(controls)
