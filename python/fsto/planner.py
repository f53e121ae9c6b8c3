"""First search, then optimize: Stage 1 (rough path), the warm start, Stage 2 (OCP) and the
verifier, wired together. A :class:`Planner` builds each NLP solver once and reuses it."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from fsto.errors import StartBlockedError
from fsto.guess import guess_from_path, straight_line_guess
from fsto.model import FloatArray, Scenario
from fsto.ocp import Guess, OcpSettings, ProblemShape, TrajectoryProblem, node_times, required_distances
from fsto.result import Path, PlanResult, PlanStatus, Stage1Report, Stage2Report, Trajectory
from fsto.rough import SearchSettings, rough_plan
from fsto.verify import verify

Init = Literal["search", "straight"]

# CasADi's symbolic core is not thread-safe: one solver is built at a time.
_BUILD_LOCK = threading.Lock()


@dataclass(frozen=True)
class PlannerSettings:
    """``init``: warm start Stage 2 from the Stage 1 path (FSTO) or from the straight line from
    start to goal (the paper's competitor, which skips Stage 1)."""

    search: SearchSettings = field(default_factory=SearchSettings)
    ocp: OcpSettings = field(default_factory=OcpSettings)
    init: Init = "search"

    def __post_init__(self) -> None:
        if self.init not in ("search", "straight"):
            raise ValueError(f"init must be 'search' or 'straight', got {self.init!r}")

    @classmethod
    def paper(cls, init: Init = "search") -> PlannerSettings:
        """The pipeline as published: Stage 1 tests the covering circle at the grid nodes' instants
        only (``mode="point"``) and moves from t = 0, Stage 2 is :meth:`OcpSettings.paper`."""
        return cls(search=SearchSettings(mode="point", start_wait=0), ocp=OcpSettings.paper(), init=init)


class Planner:
    """Plans scenarios with fixed settings, keeping the solvers it builds: one per problem shape
    (NE, number of obstacles, solver options) and per concurrent user. Safe to share between
    threads: a plan borrows an idle solver of its shape, or builds one when all are busy, and
    returns it afterwards, so threads that come and go (thread pools) reuse the same solvers.

    >>> from fsto import Planner, PlannerSettings
    >>> from fsto.scenarios import table2_case
    >>> planner = Planner()                                # fsto's defaults: fatrop, continuous-time safety
    >>> result = planner.plan(table2_case(5, seed=1))
    >>> result.status.value, result.stage2.iterations > 0
    ('success', True)
    >>> competitor = Planner(PlannerSettings(init="straight"))  # the paper's straight-line warm start
    >>> competitor.plan(table2_case(5, seed=1)).stage1.status
    'skipped'
    """

    def __init__(self, settings: PlannerSettings | None = None) -> None:
        self.settings = settings or PlannerSettings()
        self._idle: dict[ProblemShape, list[TrajectoryProblem]] = {}
        self._lock = threading.Lock()

    def solver_count(self, shape: ProblemShape) -> int:
        """How many solvers of ``shape`` are idle (all of them, between plans)."""
        with self._lock:
            return len(self._idle.get(shape, []))

    @contextmanager
    def _borrow(self, shape: ProblemShape) -> Iterator[tuple[TrajectoryProblem, bool]]:
        with self._lock:
            idle = self._idle.setdefault(shape, [])
            problem = idle.pop() if idle else None
        built = problem is None
        if problem is None:
            with _BUILD_LOCK:
                problem = TrajectoryProblem(shape)
        try:
            yield problem, built
        finally:
            with self._lock:
                self._idle[shape].append(problem)

    def plan(self, scenario: Scenario) -> PlanResult:
        clock = _Clock()
        settings = self.settings
        times = node_times(scenario, settings.ocp.elements)
        if settings.init == "search":
            stage1, guess = self._search(scenario, times)
            if guess is None:
                skipped = Stage2Report("skipped", 0.0, settings.ocp.solver, settings.init)
                return PlanResult(PlanStatus.SEARCH_FAILED, stage1, skipped, *(None, None), *clock.read())
        else:
            stage1 = Stage1Report("skipped", 0.0)
            guess = straight_line_guess(scenario, times)
        return self._optimize(scenario, times, guess, stage1, clock)

    def _search(self, scenario: Scenario, times: FloatArray) -> tuple[Stage1Report, Guess | None]:
        clock = _Clock()
        try:
            plan = rough_plan(scenario, self.settings.search)
        except StartBlockedError:
            wall, cpu = clock.read()
            return Stage1Report("start_blocked", wall, cpu), None
        rough = plan.result
        path = Path(rough.t, rough.x, rough.y, self.settings.search.node_point)
        status = str(rough.status).rsplit(".", 1)[-1].lower()
        guess = guess_from_path(scenario, times, path.t, path.x, path.y, self.settings.search.node_point) if rough.found else None
        wall, cpu = clock.read()
        return Stage1Report(status, wall, cpu, rough.expanded, path), guess

    def _optimize(self, scenario: Scenario, times: FloatArray, guess: Guess, stage1: Stage1Report, total: _Clock) -> PlanResult:
        first = self.settings.ocp
        clock = _Clock()
        positions = scenario.obstacle_positions(times)
        distances = required_distances(scenario, times, first)
        build_time = solve_time = 0.0
        for attempt, solver in enumerate((first.solver, *first.fallback), start=1):
            ocp = first if attempt == 1 else replace(first, solver=solver, max_iterations=first.fallback_iterations)
            with self._borrow(ProblemShape.of(scenario, ocp)) as (problem, built):
                solution = problem.solve(scenario, ocp, guess, positions, distances)
            build_time += problem.build_time_s if built else 0.0
            solve_time += solution.time_s
            if solution.converged:
                break
        wall, cpu = clock.read()
        stage2 = Stage2Report(
            "converged" if solution.converged else "not_converged", wall, ocp.solver, self.settings.init,
            iterations=solution.iterations, cost=solution.cost, return_status=solution.return_status,
            solve_time_s=solve_time, build_time_s=build_time, cpu_s=cpu, attempts=attempt,
        )
        states, controls = solution.states, solution.controls
        goal = scenario.goal
        x, y, theta, v, phi = states.T
        trajectory = Trajectory(
            times, x, y, theta, v, phi,
            a=np.append(controls[:, 0], goal.a), omega=np.append(controls[:, 1], goal.omega),
        )
        verification = verify(scenario, times, states, controls, require_in_map=first.keep_in_map)
        if not solution.converged:
            status = PlanStatus.NLP_FAILED
        elif not verification.passed:
            status = PlanStatus.VERIFICATION_FAILED
        else:
            status = PlanStatus.SUCCESS
        return PlanResult(status, stage1, stage2, trajectory, verification, *total.read())


class _Clock:
    """Wall time and this thread's CPU time since creation (the thread runs the Rust search and
    the solver itself, so its CPU time is the plan's)."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.thread_time()

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall, time.thread_time() - self.cpu


_DEFAULT_PLANNERS: dict[PlannerSettings, Planner] = {}
_DEFAULT_LOCK = threading.Lock()


def plan(scenario: Scenario, settings: PlannerSettings | None = None) -> PlanResult:
    """Plans one scenario with a shared :class:`Planner` per settings, so repeated calls reuse the
    built solvers.

    >>> import fsto
    >>> from fsto.scenarios import paper_example
    >>> result = fsto.plan(paper_example(seed=0))
    >>> result.success, result.verification.passed
    (True, True)
    >>> round(float(result.trajectory.x[-1]), 1), len(result.trajectory.t)
    (36.9, 81)
    >>> fsto.PlanResult.from_json(result.to_json()) == result
    True
    """
    settings = settings or PlannerSettings()
    with _DEFAULT_LOCK:
        planner = _DEFAULT_PLANNERS.get(settings) or _DEFAULT_PLANNERS.setdefault(settings, Planner(settings))
    return planner.plan(scenario)
