"""First search, then optimize: Stage 1 (rough path), the warm start, Stage 2 (OCP) and the
verifier, wired together. A :class:`Planner` builds each NLP solver once and reuses it."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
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
        return cls(ocp=OcpSettings.paper(), init=init)


class Planner:
    """Plans scenarios with fixed settings. Safe to share between threads: each thread gets its own
    solvers, built on first use for each problem shape (NE, number of obstacles, solver options).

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
        self._local = threading.local()

    def problem(self, shape: ProblemShape) -> TrajectoryProblem:
        """This thread's solver for ``shape``, built on first use."""
        return self._problem(shape)[0]

    def _problem(self, shape: ProblemShape) -> tuple[TrajectoryProblem, bool]:
        cache: dict[ProblemShape, TrajectoryProblem] = self._local.__dict__.setdefault("problems", {})
        problem = cache.get(shape)
        if problem is not None:
            return problem, False
        with _BUILD_LOCK:
            problem = cache[shape] = TrajectoryProblem(shape)
        return problem, True

    def plan(self, scenario: Scenario) -> PlanResult:
        started = time.perf_counter()
        settings = self.settings
        times = node_times(scenario, settings.ocp.elements)
        if settings.init == "search":
            stage1, guess = self._search(scenario, times)
            if guess is None:
                return PlanResult(PlanStatus.SEARCH_FAILED, stage1, Stage2Report("skipped", 0.0, settings.ocp.solver, settings.init), time_s=time.perf_counter() - started)
        else:
            stage1 = Stage1Report("skipped", 0.0)
            guess = straight_line_guess(scenario, times)
        return self._optimize(scenario, times, guess, stage1, started)

    def _search(self, scenario: Scenario, times: FloatArray) -> tuple[Stage1Report, Guess | None]:
        started = time.perf_counter()
        try:
            rough = rough_plan(scenario, self.settings.search).result
        except StartBlockedError:
            return Stage1Report("start_blocked", time.perf_counter() - started), None
        elapsed = time.perf_counter() - started
        path = Path(rough.t, rough.x, rough.y)
        report = Stage1Report(str(rough.status).rsplit(".", 1)[-1].lower(), elapsed, rough.expanded, path)
        if not rough.found:
            return report, None
        return report, guess_from_path(scenario, times, path.t, path.x, path.y)

    def _optimize(self, scenario: Scenario, times: FloatArray, guess: Guess, stage1: Stage1Report, started: float) -> PlanResult:
        ocp = self.settings.ocp
        stage2_started = time.perf_counter()
        problem, built = self._problem(ProblemShape.of(scenario, ocp))
        positions = scenario.obstacle_positions(times)
        solution = problem.solve(scenario, ocp, guess, positions, required_distances(scenario, times, ocp))
        stage2 = Stage2Report(
            "converged" if solution.converged else "not_converged",
            time.perf_counter() - stage2_started,
            ocp.solver,
            self.settings.init,
            solution.iterations,
            solution.cost,
            solution.return_status,
            solution.time_s,
            problem.build_time_s if built else 0.0,
        )
        states, controls = solution.states, solution.controls
        goal = scenario.goal
        x, y, theta, v, phi = states.T
        trajectory = Trajectory(
            times, x, y, theta, v, phi,
            a=np.append(controls[:, 0], goal.a), omega=np.append(controls[:, 1], goal.omega),
        )
        verification = verify(scenario, times, states, controls, require_in_map=ocp.keep_in_map)
        if not solution.converged:
            status = PlanStatus.NLP_FAILED
        elif not verification.passed:
            status = PlanStatus.VERIFICATION_FAILED
        else:
            status = PlanStatus.SUCCESS
        return PlanResult(status, stage1, stage2, trajectory, verification, time.perf_counter() - started)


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
