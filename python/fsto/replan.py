"""Receding-horizon replanning in closed loop (the paper's Section V.C remedy).

Every ``period`` seconds the vehicle replans from the state it has reached, over a horizon as long
as the scenario's that slides forward with the clock, and then executes the first ``period``
seconds of the plan while the obstacles follow their true trajectories. Replans start from the
previous plan shifted by one period (:meth:`fsto.Planner.plan` with ``warm_start``) and fall back
to the full pipeline when that does not end verified.

A cycle without a verified plan keeps executing the last verified plan while it lasts, and then
brakes at ``a_max`` with the steering held. The closed loop counts as safe only when the executed
motion keeps a certified clearance >= 0 from the obstacles' *true* motion in continuous time.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fsto._core import SolverDuals
from fsto.errors import LARGEST, SMALLEST, FstoError, InvalidInputError, is_count, is_number, require, shown
from fsto.model import FloatArray, Obstacle, Scenario, Shifted, State
from fsto.motion import replay
from fsto.ocp import Guess
from fsto.planner import Planner, PlannerSettings
from fsto.result import PlanResult, Trajectory
from fsto.verify import certified_clearance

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


# The most cycles one run keeps (each holds its plan): a longer closed loop runs in pieces.
MAX_CYCLES = 10_000


@dataclass(frozen=True)
class ReplanSettings:
    """``period``: seconds executed between replans, a whole number of NLP elements.
    ``duration``: seconds simulated, rounded up to whole periods (default: the scenario's horizon),
    at most ``MAX_CYCLES`` periods.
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


@dataclass(frozen=True)
class Cycle:
    """One replan: when, how the plan went, what the vehicle executed after it ("plan", "previous"
    for the rest of the last verified plan, "brake"), and the plan itself (in the cycle's clock,
    which starts at ``time``)."""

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
        trajectory = self.executed
        return {
            "format": FORMAT,
            "safe": self.safe,
            "certified_clearance": self.certified_clearance,
            "executed": PlanResult.trajectory_dict(trajectory),
            "cycles": [
                {
                    "time": c.time,
                    "status": c.status,
                    "warm": c.warm,
                    "executed": c.executed,
                    "plan_time_s": c.plan_time_s,
                    "iterations": c.iterations,
                    "error": c.error,
                    "plan": None if c.plan is None else c.plan.to_dict(),
                }
                for c in self.cycles
            ],
        }

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
        """Writes the fsto.simulation/2 file atomically; ``overwrite=False`` keeps an existing file."""
        from fsto import output

        output.write_text(path, json.dumps(self.to_dict(), allow_nan=False) + "\n", overwrite=overwrite)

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

    def run(self, scenario: Scenario) -> Simulation:
        settings = self.replan
        elements = self.planner.settings.ocp.elements
        h = scenario.horizon / elements
        steps = round(settings.period / h)
        if steps < 1 or abs(steps * h - settings.period) > 1e-9 * max(1.0, settings.period):
            raise InvalidInputError(
                f"period {settings.period:g} s must be a whole number of NLP elements of {h:g} s "
                f"(horizon {scenario.horizon:g} s / NE = {elements})"
            )
        duration = settings.duration if settings.duration is not None else scenario.horizon
        cycles_count = math.ceil(duration / settings.period - 1e-9)
        if cycles_count > MAX_CYCLES:
            raise InvalidInputError(
                f"ReplanSettings.duration: {duration:g} s of {settings.period:g} s periods is {cycles_count} cycles, more than the "
                f"{MAX_CYCLES} a run keeps in memory; simulate in shorter runs or with a longer period"
            )
        rng = np.random.default_rng(settings.noise.seed)
        self.planner.prepare([len(scenario.obstacles)], scenario.vehicle.discs, warm=True)

        state = np.array([scenario.start.x, scenario.start.y, scenario.start.theta, scenario.start.v, scenario.start.phi])
        control = np.array([scenario.start.a, scenario.start.omega])
        executed_states: list[FloatArray] = [state]
        executed_controls: list[FloatArray] = []
        # The cycle the last verified plan was made in, its trajectory and its solver's duals.
        last_plan: tuple[int, Trajectory, SolverDuals | None] | None = None
        cycles: list[Cycle] = []
        for cycle in range(cycles_count):
            now = cycle * settings.period
            drift = rng.normal(0.0, settings.noise.speed_sigma, size=(len(scenario.obstacles), 2))
            result, error = None, ""
            try:
                world = _cycle_scenario(scenario, now, state, control, drift)
                guess = None if last_plan is None else _shifted_guess(last_plan[1], last_plan[2], steps * (cycle - last_plan[0]))
                result = self.planner.plan(world, budget_s=settings.budget_s, warm_start=guess)
            except FstoError as err:
                error = str(err)
            if result is not None and result.success and result.trajectory is not None:
                last_plan, executed = (cycle, result.trajectory, result.duals), "plan"
            elif last_plan is not None and steps * (cycle - last_plan[0] + 1) <= elements:
                executed = "previous"
            else:
                last_plan, executed = None, "brake"
            if last_plan is not None:
                offset = steps * (cycle - last_plan[0])
                plan_controls = last_plan[1].controls
                piece_controls = plan_controls[offset : offset + steps]
                # The next plan starts with the control this one applies next.
                control = plan_controls[offset + steps] if offset + steps < elements else np.zeros(2)
            else:
                piece_controls = _brake(scenario, state, h, steps)
                control = np.zeros(2)
            # The vehicle makes the motion of the controls it executes, from where it is.
            nodes = np.arange(steps + 1, dtype=np.float64) * h
            piece_states = replay(nodes, state, piece_controls, scenario.vehicle.wheelbase, nodes)[1:]
            executed_states.extend(piece_states)
            executed_controls.extend(piece_controls)
            state = piece_states[-1]
            cycles.append(
                Cycle(
                    now,
                    "error" if result is None else result.status.value,
                    result is not None and result.success and result.stage2.init == "warm",
                    executed,
                    0.0 if result is None else result.time_s,
                    0 if result is None else result.stage2.iterations,
                    result,
                    error,
                )
            )
        states, controls = np.array(executed_states), np.array(executed_controls)
        t: FloatArray = np.arange(len(states), dtype=np.float64) * h
        end = np.vstack([controls, [0.0, 0.0]])
        x, y, theta, v, phi = states.T
        trajectory = Trajectory(
            t, x, y, theta, v, phi, end[:, 0], end[:, 1], wheelbase=scenario.vehicle.wheelbase, scheme="exact", substeps=0
        )
        clearance = certified_clearance(scenario, t, states[0], controls) if scenario.obstacles else None
        return Simulation(tuple(cycles), trajectory, clearance)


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
