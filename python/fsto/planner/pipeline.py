"""First search, then optimize, wired together: the :class:`Planner` runs the strategy's attempts
(:mod:`fsto.planner.strategy`), each Stage 1 (a rough path), a warm start, Stage 2 (a chain of
solves) and the verifier, within an optional time budget."""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fsto._core import SearchStatus
from fsto.errors import InvalidInputError, is_number, shown
from fsto.guess import guess_from_path, straight_line_guess
from fsto.model import FloatArray, Scenario, Vehicle
from fsto.ocp import Guess, OcpSettings, OcpSolution, ProblemShape, TrajectoryProblem, node_times, required_distances, terminal_requirements
from fsto.planner.pool import SolverPool
from fsto.planner.strategy import COARSE_ELEMENT_S, Attempt, PlannerSettings, Rough, When
from fsto.planner.watchdog import stall_limit, watched_solve
from fsto.reach import first_conflict
from fsto.result import GoalReport, Path, PlanResult, PlanStatus, Stage1Report, Stage1Status, Stage2Report, Stage2Status, Trajectory
from fsto.rough import Blocked, SearchSettings, plan_rough, start_hold_layers, start_wait_layers
from fsto.scenarios import table2_case
from fsto.verify import Tolerances, verify

# Plan outcomes that another attempt may turn into a verified trajectory.
_STAGE2_FAILURES = (PlanStatus.NLP_FAILED, PlanStatus.VERIFICATION_FAILED)
# Searches that left the start and found no way on, which other moves may find.
_NO_PATH = (Stage1Status.NO_PATH, Stage1Status.EXPANSION_LIMIT)
# Room kept for the verifier and the result after the solver returns, out of a budget.
VERIFY_RESERVE_S = 0.002
# An unconverged solution fails whatever the verifier finds, and is often far from clear: its
# report is the first spacing's certificate alone, without the finer second look at five times
# the samples (a proof where it passes, only looser).
UNCONVERGED_TOLERANCES = Tolerances(sample_step=Tolerances().first_step)


class Planner:
    """Plans scenarios with fixed settings, keeping the solvers it builds: one per problem shape
    (NE, number of obstacles, solver options) and per concurrent user. Safe to share between
    threads: a plan borrows an idle solver of its shape, or builds one when all are busy, and
    returns it afterwards.

    >>> from fsto import Planner, PlannerSettings
    >>> from fsto.scenarios import table2_case
    >>> planner = Planner()                                # fsto's defaults: the Riccati solver, continuous-time safety
    >>> result = planner.plan(table2_case(5, seed=1))
    >>> result.status.value, result.stage2.iterations > 0
    ('success', True)
    >>> competitor = Planner(PlannerSettings(init="straight"))  # the paper's straight-line warm start
    >>> competitor.plan(table2_case(5, seed=1)).stage1.status.value
    'skipped'
    """

    def __init__(self, settings: PlannerSettings | None = None) -> None:
        self._settings = settings or PlannerSettings()
        self._pool = SolverPool()
        # The frozen settings' attempts, without and with a warm start, on scenes without and with
        # static geometry, on elements up to and longer than COARSE_ELEMENT_S: a plan only reads them.
        self._strategies = {
            (warm, static, coarse): self._settings.strategy(warm=warm, static=static, coarse=coarse)
            for warm, static, coarse in itertools.product((False, True), repeat=3)
        }
        self._max_elements = max(ocp.elements for ocp in self._settings.solve_settings())
        # Planners of these settings on more elements, for horizons whose elements would be longer
        # than OcpSettings.max_element_s, made on first use.
        self._finer: dict[int, Planner] = {}
        self._finer_lock = threading.Lock()

    @property
    def settings(self) -> PlannerSettings:
        """The settings every plan of this planner uses (fixed: make another planner for others)."""
        return self._settings

    def elements_for(self, scenario: Scenario) -> int:
        """NE a plan of ``scenario`` discretizes with (:meth:`fsto.OcpSettings.elements_for`)."""
        return self._settings.ocp.elements_for(scenario)

    def planner_for(self, scenario: Scenario) -> Planner:
        """The planner that plans ``scenario``: this one, or where its horizon needs more elements
        (:meth:`elements_for`), the one of these settings on that count, made on first use. Its
        :meth:`prepare` builds the solvers such plans use."""
        elements = self.elements_for(scenario)
        if elements == self._settings.ocp.elements:
            return self
        with self._finer_lock:
            planner = self._finer.get(elements)
            if planner is None:
                ocp = replace(self._settings.ocp, elements=elements)
                planner = self._finer[elements] = Planner(replace(self._settings, ocp=ocp))
        return planner

    def solver_count(self, shape: ProblemShape) -> int:
        """How many solvers of ``shape`` are idle (all of them, between plans)."""
        return self._pool.count(shape)

    def prepare(self, obstacle_counts: Iterable[int], discs: int = 1, warm: bool = False) -> int:
        """Builds, ahead of time, every solver plans with these obstacle counts (and a vehicle of
        this many footprint discs) may need, deadline caps included, so that no plan pays for a
        build; with ``warm``, those of warm-started plans too. Each new solver without a deadline
        cap also solves a Table II case once: a solver allocates its working memory on its first
        solve, which would otherwise land in whichever plan first falls back to it, as a step in
        resident memory. Returns how many were built."""
        built = 0
        obstacle_counts = list(obstacle_counts)
        for count in obstacle_counts:
            self._check_size(count, discs)
        for count in obstacle_counts:
            scenario = table2_case(count, seed=0, vehicle=Vehicle(discs=discs))
            for ocp in self.settings.solve_settings():
                times = node_times(scenario, ocp.elements)
                guess = straight_line_guess(scenario, times)
                positions = scenario.obstacle_positions(times)
                base = ProblemShape.of(scenario, ocp)
                distances = required_distances(scenario, times, ocp)
                terminal = terminal_requirements(scenario, ocp) if ocp.terminal_safety > 0 else None

                def first_solve(
                    problem: TrajectoryProblem,
                    ocp: OcpSettings = ocp,
                    terminal: Any = terminal,
                    distances: Any = distances,
                    guess: Guess = guess,
                    positions: FloatArray = positions,
                    scenario: Scenario = scenario,
                ) -> OcpSolution:
                    return problem.solve(scenario, ocp, guess, positions, distances, None, terminal)

                kinds = [base, replace(base, warm=True)] if warm and ocp == self.settings.ocp else [base]
                # Budgeted plans skip the attempts on other element counts: those need no caps.
                capped = ocp.elements == self.settings.ocp.elements
                for kind in kinds:
                    shapes = (
                        [replace(kind, max_iterations=cap) for cap in self._pool.caps(kind)]
                        if kind.solver == "fatrop" and capped
                        else [kind]
                    )
                    for shape in shapes:
                        if self._pool.count(shape):
                            continue
                        if shape == kind:
                            watched_solve(self._pool, shape, stall_limit(self._pool, shape, None), first_solve)
                        else:
                            # Deadline caps serve budgeted plans only; a first solve of each would
                            # hold memory in every process, budgeted or not.
                            self._pool.give_back(shape, self._pool.checkout(shape)[0])
                        built += 1
        return built

    def _check_size(self, obstacles: int, discs: int) -> None:
        """Refuses, before anything is built, a problem with more collision rows than allowed."""
        elements = self._max_elements
        rows = elements * discs * obstacles
        limit = self.settings.ocp.max_collision_rows
        if rows > limit:
            raise InvalidInputError(
                f"OcpSettings.max_collision_rows: {obstacles} obstacles x {discs} discs x {elements} elements make {rows} collision rows, "
                f"more than {limit}; plan with fewer obstacles (those that can come near), or raise the limit (build time and "
                "memory grow with it)"
            )

    def plan(self, scenario: Scenario, *, budget_s: float | None = None, warm_start: Guess | None = None) -> PlanResult:
        """Plans ``scenario`` by the settings' strategy (:meth:`PlannerSettings.strategy`).

        With ``budget_s``, the plan returns within about that many seconds: Stage 1 stops when it
        is spent, Stage 2 gets the remainder (the Riccati solver and IPOPT through a stop at the
        iteration that reaches it, fatrop through an iteration cap that fits it), and a plan cut
        short says ``deadline``; its trajectory is the last iterate, safe to use only when its
        ``verification`` passed. A budgeted plan never builds a CasADi solver, whose build cannot
        be cut short: where it would need one :meth:`prepare` did not build, it ends there as
        ``deadline``. Call :meth:`prepare` first.

        ``warm_start``: values for every NLP variable, e.g. the previous plan shifted in time; the
        first attempt solves from there, skipping Stage 1, with a barrier that starts small
        (:data:`fsto.ocp.WARM_MU_INIT`). When it does not end verified, the plan goes on as without
        it, within what is left of the budget; a warm plan's ``stage2.init`` is "warm". It must fit
        :meth:`elements_for` of the scenario: a horizon longer than ``OcpSettings.elements`` x
        ``max_element_s`` is planned on more elements, by a planner of these settings on that
        count (:meth:`planner_for`, whose :meth:`prepare` builds its solvers)."""
        if not isinstance(scenario, Scenario):
            raise InvalidInputError(f"scenario: must be an fsto.Scenario, got {shown(scenario)}")
        planner = self.planner_for(scenario)
        if planner is not self:
            return planner.plan(scenario, budget_s=budget_s, warm_start=warm_start)
        self._check_size(len(scenario.obstacles), scenario.vehicle.discs)
        if budget_s is not None and not (is_number(budget_s) and budget_s > 0):
            raise InvalidInputError(f"budget_s: must be a finite number of seconds > 0, got {shown(budget_s)}")
        if warm_start is not None:
            nodes = self.settings.ocp.elements + 1
            expected = (nodes, 5), (nodes - 1, 2)
            if (warm_start.states.shape, warm_start.controls.shape) != expected:
                raise InvalidInputError(
                    f"warm_start: states {warm_start.states.shape} and controls {warm_start.controls.shape} do not fit "
                    f"NE = {self.settings.ocp.elements}, which needs {expected[0]} and {expected[1]}"
                )
        clock = _Clock()
        run = _Run(self, scenario, clock, None if budget_s is None else clock.wall + budget_s, warm_start)
        coarse = scenario.horizon / self._settings.ocp.elements > COARSE_ELEMENT_S
        result = run.execute(self._strategies[warm_start is not None, bool(scenario.static), coarse])
        if result.trajectory is None:
            return result
        tolerance = self.settings.goal_tolerance
        goal = GoalReport.of(result.trajectory, scenario.goal, scenario.vehicle.centre_offset, tolerance)
        status = PlanStatus.GOAL_NOT_REACHED if result.success and goal.reached is False else result.status
        return replace(result, status=status, goal=goal)


@dataclass
class _Run:
    """One plan in progress: the strategy's executor, with the state its conditions read."""

    planner: Planner
    scenario: Scenario
    clock: _Clock
    deadline: float | None
    warm_start: Guess | None

    def out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def execute(self, attempts: Iterable[Attempt]) -> PlanResult:
        result: PlanResult | None = None
        blocked, retries, unconverged = False, 0, False
        search = self.planner.settings.search
        first_wait = waited = start_wait_layers(self.scenario, search)
        hold: int | None = None
        for attempt in attempts:
            if attempt.when is When.WARM:
                warm = self.attempt(attempt, ())
                if warm.status in (PlanStatus.SUCCESS, PlanStatus.INFEASIBLE) or self.out_of_time():
                    return warm
                continue
            if attempt.when is When.FIRST:
                result = self.attempt(attempt, attempt.searches)
                blocked = result.stage1.status is Stage1Status.START_BLOCKED
                unconverged = result.status is PlanStatus.NLP_FAILED
                continue
            assert result is not None
            failed = result.status in _STAGE2_FAILURES
            if attempt.when is When.STAGE2_FAILED:
                applies = failed and not blocked
            elif attempt.when is When.STAGE2_UNCONVERGED:
                applies = failed and not blocked and unconverged
            elif attempt.when is When.STAGE2_FAILED_OR_NO_PATH:
                applies = (failed and not blocked) or result.stage1.status in _NO_PATH
            elif attempt.when is When.SEARCH_FAILED:
                applies = result.status is PlanStatus.SEARCH_FAILED
            else:
                applies = failed or blocked
            if not applies or (attempt.unbudgeted and self.deadline is not None):
                continue
            searches = attempt.searches
            if attempt.wait_s is not None:
                layers = math.ceil(attempt.wait_s / search.dt - 1e-9)
                if layers <= waited:
                    continue
                waited = layers
                searches = tuple(replace(s, start_wait=layers) for s in searches)
            if attempt.hold:
                hold = start_hold_layers(self.scenario, search) if hold is None else hold
                if not (blocked or hold > first_wait):
                    continue
                searches = tuple(replace(s, start_wait=max(hold, first_wait)) for s in searches)
            if self.out_of_time():
                break
            retries += 1
            again = self.attempt(attempt, searches)
            unconverged = unconverged or again.status is PlanStatus.NLP_FAILED
            if attempt.rough is Rough.STRAIGHT:
                # The straight line stands in for the rough path no search found: the plan reports that search.
                again = replace(again, stage1=result.stage1)
            # A search that finds nothing says less than the failed plan before it; a plan from a
            # start Stage 1 calls blocked, or from the straight line after every search found
            # nothing, stands only where it verified.
            if (
                (again.status is PlanStatus.SUCCESS)
                if (blocked or attempt.rough is Rough.STRAIGHT)
                else again.status is not PlanStatus.SEARCH_FAILED
            ):
                result, blocked = again, False
        assert result is not None
        if not retries:
            return result
        # The plan's times cover every attempt, the ones whose results were dropped too.
        wall, cpu = self.clock.read()
        return replace(result, stage1=replace(result.stage1, retries=retries), time_s=wall, cpu_s=cpu)

    def attempt(self, attempt: Attempt, searches: tuple[SearchSettings, ...]) -> PlanResult:
        """One attempt: its warm start (Stage 1's rough path from the first of ``searches`` that
        finds one, the straight line or the given guess), then Stage 2 and the verifier."""
        times = node_times(self.scenario, attempt.ocp.elements)
        if attempt.rough is Rough.GIVEN:
            assert self.warm_start is not None
            return self.optimize(attempt, times, self.warm_start, Stage1Report(Stage1Status.SKIPPED, 0.0))
        if attempt.rough is Rough.STRAIGHT:
            return self.optimize(attempt, times, straight_line_guess(self.scenario, times), Stage1Report(Stage1Status.SKIPPED, 0.0))
        stage1, guess = self.search(times, searches)
        if guess is None:
            skipped = Stage2Report(Stage2Status.SKIPPED, 0.0, attempt.ocp.solver, self.planner.settings.init)
            status = PlanStatus.DEADLINE if stage1.status is Stage1Status.TIME_LIMIT else PlanStatus.SEARCH_FAILED
            return PlanResult(status, stage1, skipped, None, None, *self.clock.read())
        return self.optimize(attempt, times, guess, stage1)

    def search(self, times: FloatArray, searches: tuple[SearchSettings, ...]) -> tuple[Stage1Report, Guess | None]:
        """Stage 1 with each of ``searches`` in turn until one finds a path; a blocked start is
        reported by the first."""
        clock = _Clock()
        rough, used = None, searches[0]
        for settings in searches:
            left = None if self.deadline is None else max(0.0, self.deadline - time.perf_counter())
            plan = plan_rough(self.scenario, settings, time_limit_s=left)
            if isinstance(plan, Blocked):
                if rough is None and settings is searches[0]:
                    wall, cpu = clock.read()
                    return Stage1Report(Stage1Status.START_BLOCKED, wall, cpu), None
                continue
            if rough is None or plan.result.found:
                rough, used = plan.result, settings
            # Only a search that proved there is no path gives way to the next.
            if plan.result.status != SearchStatus.NO_PATH:
                break
        assert rough is not None
        first = searches[0]
        path = Path(rough.t, rough.x, rough.y, first.node_point)
        status = Stage1Status(str(rough.status).rsplit(".", 1)[-1].lower())
        guess = guess_from_path(self.scenario, times, path.t, path.x, path.y, first.node_point) if rough.found else None
        wall, cpu = clock.read()
        return Stage1Report(status, wall, cpu, rough.expanded, path, mode=used.mode, hold=not first.check_wait), guess

    def optimize(self, attempt: Attempt, times: FloatArray, guess: Guess, stage1: Stage1Report) -> PlanResult:
        """Stage 2 on the nodes ``times``: the proof of infeasibility, the attempt's chain of solves
        until one converges, then the verifier."""
        scenario, pool, total = self.scenario, self.planner._pool, self.clock
        first, warm = attempt.ocp, attempt.rough is Rough.GIVEN
        init = "warm" if warm else "straight" if attempt.rough is Rough.STRAIGHT else self.planner.settings.init
        clock = _Clock()
        positions = scenario.obstacle_positions(times)
        distances = required_distances(scenario, times, first, positions)
        terminal = terminal_requirements(scenario, first) if first.terminal_safety > 0 else None
        conflict = first_conflict(scenario, times, positions, None if terminal is None else terminal[0], first.terminal_safety)
        if conflict is not None:
            wall, cpu = clock.read()
            proof = Stage2Report(
                Stage2Status.INFEASIBLE, wall, first.solver, init, return_status=conflict, cpu_s=cpu, elements=first.elements
            )
            return PlanResult(PlanStatus.INFEASIBLE, stage1, proof, None, None, *total.read())
        solver_deadline = None if self.deadline is None else self.deadline - VERIFY_RESERVE_S
        build_time = solve_time = 0.0
        solution, ran_out, count, solved_by = None, False, 0, first
        stalled: list[str] = []
        for ocp in attempt.solves_for(bool(scenario.static)):
            count += 1
            shape = replace(ProblemShape.of(scenario, ocp), warm=warm)
            if solver_deadline is not None:
                cap = pool.fitting_cap(shape, solver_deadline - time.perf_counter())
                if cap is None:
                    ran_out = True
                    break
                shape = replace(shape, max_iterations=cap)
                if shape.solver != "riccati" and not pool.count(shape):
                    # A CasADi build takes from a third of a second to many and cannot be cut short:
                    # a budgeted plan solves with prepared solvers only (Planner.prepare).
                    ran_out = True
                    break

            def call(problem: TrajectoryProblem, ocp: OcpSettings = ocp) -> OcpSolution:
                return problem.solve(scenario, ocp, guess, positions, distances, solver_deadline, terminal)

            limit = stall_limit(pool, shape, solver_deadline)
            returned, built_s, worker_cpu = watched_solve(pool, shape, limit, call)
            build_time += built_s
            for clock_ in (clock, total):
                clock_.add_cpu(worker_cpu)
            if returned is None:
                stalled.append(f"{shape.solver} did not return within {limit:.3g} s")
                if solver_deadline is not None and time.perf_counter() >= solver_deadline:
                    ran_out = True
                    break
                continue
            solution, solved_by = returned, ocp
            pool.learn(shape, solution.iterations, solution.time_s)
            solve_time += solution.time_s
            if solution.converged:
                break
            if solver_deadline is not None and time.perf_counter() >= solver_deadline - pool.rate(shape):
                ran_out = True
                break
        wall, cpu = clock.read()
        if solution is None:
            if not stalled:
                skipped = Stage2Report(Stage2Status.SKIPPED, wall, first.solver, init, cpu_s=cpu, elements=first.elements)
                return PlanResult(PlanStatus.DEADLINE, stage1, skipped, None, None, *total.read())
            lost = Stage2Report(
                Stage2Status.STALLED,
                wall,
                first.solver,
                init,
                return_status="; ".join(stalled) + " (its thread was left to it)",
                build_time_s=build_time,
                cpu_s=cpu,
                attempts=count,
                elements=first.elements,
            )
            return PlanResult(PlanStatus.DEADLINE if ran_out else PlanStatus.NLP_FAILED, stage1, lost, None, None, *total.read())
        stage2 = Stage2Report(
            Stage2Status.CONVERGED if solution.converged else Stage2Status.NOT_CONVERGED,
            wall,
            solved_by.solver,
            init,
            iterations=solution.iterations,
            cost=solution.cost,
            return_status=solution.return_status,
            solve_time_s=solve_time,
            build_time_s=build_time,
            cpu_s=cpu,
            attempts=count,
            elements=first.elements,
        )
        states, controls = solution.states, solution.controls
        goal = scenario.goal
        x, y, theta, v, phi = states.T
        trajectory = Trajectory(
            times,
            x,
            y,
            theta,
            v,
            phi,
            a=np.append(controls[:, 0], goal.a),
            omega=np.append(controls[:, 1], goal.omega),
            wheelbase=scenario.vehicle.wheelbase,
            scheme=solved_by.scheme,
            substeps=solved_by.substeps_for(scenario),
        )
        verification = verify(
            scenario,
            times,
            states,
            controls,
            require_in_map=first.keep_in_map,
            terminal_safety=first.terminal_safety,
            tolerances=Tolerances() if solution.converged else UNCONVERGED_TOLERANCES,
        )
        if not solution.converged:
            status = PlanStatus.DEADLINE if ran_out else PlanStatus.NLP_FAILED
        elif not verification.passed:
            status = PlanStatus.VERIFICATION_FAILED
        else:
            status = PlanStatus.SUCCESS
        return PlanResult(status, stage1, stage2, trajectory, verification, *total.read(), duals=solution.duals)


class _Clock:
    """Wall time and CPU time since creation: this thread's (it runs the Rust search), plus what
    :meth:`add_cpu` counts for a solver's worker thread."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.thread_time()
        self.other_cpu = 0.0

    def add_cpu(self, seconds: float) -> None:
        """Counts CPU time the plan spent on another thread (the watched solver's)."""
        self.other_cpu += seconds

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall, time.thread_time() - self.cpu + self.other_cpu


_DEFAULT_PLANNERS: dict[PlannerSettings, Planner] = {}
_DEFAULT_LOCK = threading.Lock()


def plan(
    scenario: Scenario, settings: PlannerSettings | None = None, *, budget_s: float | None = None, warm_start: Guess | None = None
) -> PlanResult:
    """Plans one scenario as :meth:`Planner.plan` does, with a shared :class:`Planner` per settings,
    so repeated calls reuse the built solvers.

    >>> import fsto
    >>> from fsto.scenarios import paper_example
    >>> result = fsto.plan(paper_example(seed=0))
    >>> result.success, result.verification.passed
    (True, True)
    >>> len(result.trajectory.t)
    81
    >>> fsto.PlanResult.from_json(result.to_json()) == result
    True
    """
    settings = settings or PlannerSettings()
    with _DEFAULT_LOCK:
        planner = _DEFAULT_PLANNERS.get(settings) or _DEFAULT_PLANNERS.setdefault(settings, Planner(settings))
    return planner.plan(scenario, budget_s=budget_s, warm_start=warm_start)
