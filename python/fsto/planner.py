"""First search, then optimize: Stage 1 (rough path), the warm start, Stage 2 (OCP) and the
verifier, wired together. A :class:`Planner` builds each NLP solver once and reuses it."""

from __future__ import annotations

import math
import os
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from fsto._core import SearchStatus
from fsto.errors import InvalidInputError, StartBlockedError
from fsto.guess import guess_from_path, straight_line_guess
from fsto.model import FloatArray, Scenario, Vehicle
from fsto.ocp import Guess, OcpSettings, OcpSolution, ProblemShape, TrajectoryProblem, node_times, required_distances, terminal_requirements
from fsto.reach import first_conflict
from fsto.result import Path, PlanResult, PlanStatus, Stage1Report, Stage2Report, Trajectory
from fsto.rough import RoughPlan, SearchSettings, rough_plan, start_hold_layers, start_wait_layers
from fsto.scenarios import table2_case
from fsto.verify import verify

Init = Literal["search", "straight"]

# Plan outcomes that another rough path may turn into a verified trajectory.
_STAGE2_FAILURES = (PlanStatus.NLP_FAILED, PlanStatus.VERIFICATION_FAILED)

# CasADi's symbolic core is not thread-safe: one solver is built at a time.
_BUILD_LOCK = threading.Lock()


@dataclass(frozen=True)
class PlannerSettings:
    """``init``: warm start Stage 2 from the Stage 1 path (FSTO) or from the straight line from
    start to goal (the paper's competitor, which skips Stage 1).

    ``retry_waits``: when Stage 2 does not end verified, Stage 1 runs again with its path waiting
    this many seconds at the start (each value in turn, if longer than the wait already tried) and
    Stage 2 starts over from that path, within what is left of any budget. A vehicle at rest lags
    a path that leaves early, and the warm start then threads a gap the vehicle cannot reach in
    time: of 10 Table II cases that failed to verify, 9 planned verified with a 2 s wait.

    ``retry_moves``: then, while the plan still does not verify, Stage 1 runs with each of these
    move sets in turn (with the start wait of ``search``). The paper's forward moves never turn
    back or step aside in place, and a warm start that cannot either may lead Stage 2 into an
    obstacle it cannot leave. Of the 7 cases of 500 at N_obs = 10 on the Table II generator that a
    2 s wait left unverified, waits of 4 and 6 s verified 3 and the eight neighbours 2 more.

    ``retry_elements``: then, while the plan still does not verify, Stage 2 runs again from the
    first Stage 1 path on each of these element counts NE in turn, with the first solver alone;
    the trajectory then has that many elements (``stage2.elements``). Shorter elements shrink the
    margin each node keeps for the motion between nodes and let the Euler model turn sooner, which
    decides marginal cases where an obstacle closes in on the start: of the 22 plans of 5000
    Table II cases (500 per N_obs) that no other retry verified, twice the elements verified 13.
    Plans with a budget skip this retry, whose solvers have no deadline caps. Its solvers are
    the largest a plan holds (about 22 MiB each once solved, one per obstacle count).

    ``retry_hold``: last, while the plan still does not verify and an obstacle reaches the vehicle
    at rest at the start, or at once when Stage 1 calls the start blocked: Stage 1 runs with its
    path holding at the start, unchecked, through the first such encounter
    (:func:`fsto.rough.start_hold_layers`) and leaving from the first layer after it from which a
    move leaves (``SearchSettings.check_wait`` off, ``stage1.hold``), and Stage 2 runs with the
    first solver alone on NE and then on each of ``retry_elements``. Stage 2 backs off or edges aside to let the obstacle pass,
    which no grid path expresses at a start on the map's edge.
    Of the 10 plans of 5000 Table II cases (500 per N_obs) that no other retry verified, it
    verified all 10, and of the 92 of 10,000 whose start Stage 1 called blocked, 63. From a
    blocked start its plan stands only when it verifies; otherwise the plan reports the blocked
    start.
    """

    search: SearchSettings = field(default_factory=SearchSettings)
    ocp: OcpSettings = field(default_factory=OcpSettings)
    init: Init = "search"
    retry_waits: tuple[float, ...] = (2.0, 4.0, 6.0, 8.0)
    retry_moves: tuple[Literal["forward", "omni"], ...] = ("omni",)
    retry_elements: tuple[int, ...] = (160,)
    retry_hold: bool = True

    def __post_init__(self) -> None:
        if self.init not in ("search", "straight"):
            raise ValueError(f"init must be 'search' or 'straight', got {self.init!r}")
        if not all(math.isfinite(w) and w >= 0 for w in self.retry_waits):
            raise ValueError(f"retry_waits must be finite seconds >= 0, got {self.retry_waits!r}")
        if not all(moves in ("forward", "omni") for moves in self.retry_moves):
            raise ValueError(f"retry_moves must name move sets 'forward' or 'omni', got {self.retry_moves!r}")
        if not all(isinstance(n, int) and n >= 2 for n in self.retry_elements):
            raise ValueError(f"retry_elements must be element counts >= 2, got {self.retry_elements!r}")

    @classmethod
    def paper(cls, init: Init = "search") -> PlannerSettings:
        """The pipeline as published: Stage 1 tests the covering circle at the grid nodes' instants
        only (``mode="point"``) and moves from t = 0, Stage 2 is :meth:`OcpSettings.paper`."""
        return cls(
            search=SearchSettings(mode="point", start_wait=0), ocp=OcpSettings.paper(), init=init, retry_waits=(), retry_moves=(),
            retry_elements=(), retry_hold=False,
        )

    def element_retries(self) -> list[OcpSettings]:
        """Stage 2 of the ``retry_elements`` retries: the first solver alone on each other NE."""
        return [replace(self.ocp, elements=n, fallback=()) for n in self.retry_elements if n != self.ocp.elements]

    def solve_settings(self) -> list[OcpSettings]:
        """Every discretization and solver a plan may run Stage 2 with: the chain of
        :meth:`OcpSettings.attempts`, then :meth:`element_retries`."""
        return [*self.ocp.attempts(), *self.element_retries()]


class Planner:
    """Plans scenarios with fixed settings, keeping the solvers it builds: one per problem shape
    (NE, number of obstacles, solver options) and per concurrent user. Safe to share between
    threads: a plan borrows an idle solver of its shape, or builds one when all are busy, and
    returns it afterwards, so threads that come and go (thread pools) reuse the same solvers.

    >>> from fsto import Planner, PlannerSettings
    >>> from fsto.scenarios import table2_case
    >>> planner = Planner()                                # fsto's defaults: the Riccati solver, continuous-time safety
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
        self._rates: dict[ProblemShape, float] = {}
        self._lock = threading.Lock()

    def solver_count(self, shape: ProblemShape) -> int:
        """How many solvers of ``shape`` are idle (all of them, between plans)."""
        with self._lock:
            return len(self._idle.get(shape, []))

    def _checkout(self, shape: ProblemShape) -> tuple[TrajectoryProblem, float]:
        """An idle solver of ``shape``, or a new one; and the seconds spent building it."""
        with self._lock:
            idle = self._idle.setdefault(shape, [])
            problem = idle.pop() if idle else None
        if problem is not None:
            return problem, 0.0
        with _BUILD_LOCK:
            problem = TrajectoryProblem(shape)
        return problem, problem.build_time_s

    def _give_back(self, shape: ProblemShape, problem: TrajectoryProblem) -> None:
        with self._lock:
            self._idle[shape].append(problem)

    def prepare(self, obstacle_counts: Iterable[int], discs: int = 1, warm: bool = False) -> int:
        """Builds, ahead of time, every solver plans with these obstacle counts (and a vehicle of
        this many footprint discs) may need, deadline caps included, so that no plan pays for a
        build; with ``warm``, those of warm-started plans too. Each new solver without a deadline
        cap also solves a Table II case once: a solver allocates its working memory on its first
        solve (IPOPT about 1 MB), which would otherwise land in whichever plan first falls back
        to it, as a step in resident memory. Returns how many were built."""
        built = 0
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
                    problem: TrajectoryProblem, ocp: OcpSettings = ocp, terminal: Any = terminal, distances: Any = distances,
                    guess: Guess = guess, positions: FloatArray = positions,
                ) -> OcpSolution:
                    return problem.solve(scenario, ocp, guess, positions, distances, None, terminal)

                kinds = [base, replace(base, warm=True)] if warm and ocp == self.settings.ocp else [base]
                # Budgeted plans skip the retries on other element counts: those need no caps.
                capped = ocp.elements == self.settings.ocp.elements
                for kind in kinds:
                    shapes = [replace(kind, max_iterations=cap) for cap in self._caps(kind)] if kind.solver == "fatrop" and capped else [kind]
                    for shape in shapes:
                        if self.solver_count(shape):
                            continue
                        if shape == kind:
                            self._watched_solve(shape, self._stall_limit(shape, None), first_solve)
                        else:
                            # Deadline caps serve budgeted plans only; a first solve of each would
                            # hold about 4.5 MB per cap in every process, budgeted or not.
                            self._give_back(shape, self._checkout(shape)[0])
                        built += 1
        return built

    def plan(self, scenario: Scenario, *, budget_s: float | None = None, warm_start: Guess | None = None) -> PlanResult:
        """Plans ``scenario``. With ``budget_s``, the plan returns within about that many seconds:
        Stage 1 stops when it is spent, Stage 2 gets the remainder (the Riccati solver and IPOPT
        through a stop before or after the iteration that passes it, fatrop through an iteration
        cap that fits it), and a plan cut
        short says ``deadline``; its trajectory is the last iterate, safe to use only when its
        ``verification`` passed. Call :meth:`prepare` first so that no solver is built in a plan.

        ``warm_start``: values for every NLP variable, e.g. the previous plan shifted in time; the
        first solve starts there, skipping Stage 1, with a barrier that starts small
        (:data:`fsto.ocp.WARM_MU_INIT`). When it does not end verified, the plan starts over as
        without it, within what is left of the budget; a warm plan's ``stage2.init`` is "warm"."""
        if budget_s is not None and not (math.isfinite(budget_s) and budget_s > 0):
            raise InvalidInputError(f"budget_s must be a finite number > 0, got {budget_s}")
        clock = _Clock()
        deadline = None if budget_s is None else clock.wall + budget_s
        settings = self.settings
        times = node_times(scenario, settings.ocp.elements)
        if warm_start is not None:
            expected = (len(times), 5), (len(times) - 1, 2)
            if (warm_start.states.shape, warm_start.controls.shape) != expected:
                raise InvalidInputError(
                    f"warm_start: states {warm_start.states.shape} and controls {warm_start.controls.shape} do not fit "
                    f"NE = {settings.ocp.elements}, which needs {expected[0]} and {expected[1]}"
                )
            warm = self._optimize(scenario, settings.ocp, times, warm_start, Stage1Report("skipped", 0.0), clock, deadline, warm=True)
            if warm.status in (PlanStatus.SUCCESS, PlanStatus.INFEASIBLE) or (deadline is not None and time.perf_counter() >= deadline):
                return warm
        if settings.init == "straight":
            return self._optimize(scenario, settings.ocp, times, straight_line_guess(scenario, times), Stage1Report("skipped", 0.0), clock, deadline)
        search = settings.search
        waited = first_wait = start_wait_layers(scenario, search)
        result = self._search_then_optimize(scenario, search, settings.ocp, clock, deadline)
        blocked = result.stage1.status == "start_blocked"
        if not (blocked or result.status in _STAGE2_FAILURES):
            return result
        # Retries tried in turn while the plan fails in Stage 2: longer waits at the start, other
        # move sets, (without a budget) finer discretizations, then a hold through an obstacle at
        # the start, the only one that can help a start Stage 1 calls blocked.
        variants = []
        if not blocked:
            for seconds in settings.retry_waits:
                layers = math.ceil(seconds / search.dt - 1e-9)
                if layers > waited:
                    variants.append((replace(search, start_wait=layers), settings.ocp))
                    waited = layers
            variants += [(replace(search, moves=moves), settings.ocp) for moves in settings.retry_moves if moves != search.moves]
            if deadline is None:
                variants += [(search, ocp) for ocp in settings.element_retries()]
        if settings.retry_hold:
            hold = start_hold_layers(scenario, search)
            if blocked or hold > first_wait:
                held = replace(search, start_wait=max(hold, first_wait), check_wait=False)
                first_solver = replace(settings.ocp, fallback=())
                variants += [(held, ocp) for ocp in [first_solver, *(settings.element_retries() if deadline is None else [])]]
        retries = 0
        for variant, ocp in variants:
            if not (blocked or result.status in _STAGE2_FAILURES) or (deadline is not None and time.perf_counter() >= deadline):
                break
            retries += 1
            again = self._search_then_optimize(scenario, variant, ocp, clock, deadline)
            # A search that finds nothing says less than the failed plan before it, and a plan
            # from a start Stage 1 calls blocked stands only where it verified.
            if again.status is not PlanStatus.SEARCH_FAILED and (not blocked or again.status is PlanStatus.SUCCESS):
                result, blocked = again, False
        if not retries:
            return result
        # The plan's times cover every run, the ones whose results were dropped too.
        wall, cpu = clock.read()
        return replace(result, stage1=replace(result.stage1, retries=retries), time_s=wall, cpu_s=cpu)

    def _search_then_optimize(
        self, scenario: Scenario, search: SearchSettings, ocp: OcpSettings, clock: _Clock, deadline: float | None
    ) -> PlanResult:
        times = node_times(scenario, ocp.elements)
        stage1, guess = self._search(scenario, times, search, deadline)
        if guess is None:
            skipped = Stage2Report("skipped", 0.0, ocp.solver, self.settings.init)
            status = PlanStatus.DEADLINE if stage1.status == "time_limit" else PlanStatus.SEARCH_FAILED
            return PlanResult(status, stage1, skipped, *(None, None), *clock.read())
        return self._optimize(scenario, ocp, times, guess, stage1, clock, deadline)

    def _search(self, scenario: Scenario, times: FloatArray, search: SearchSettings, deadline: float | None) -> tuple[Stage1Report, Guess | None]:
        clock = _Clock()

        def in_time(settings: SearchSettings) -> RoughPlan:
            return rough_plan(scenario, settings, time_limit_s=None if deadline is None else max(0.0, deadline - time.perf_counter()))

        try:
            plan = in_time(search)
        except StartBlockedError:
            wall, cpu = clock.read()
            return Stage1Report("start_blocked", wall, cpu), None
        rough, mode = plan.result, search.mode
        if rough.status == SearchStatus.NO_PATH and search.mode == "swept" and search.point_fallback:
            try:
                point = in_time(replace(search, mode="point")).result
            except StartBlockedError:
                point = None
            if point is not None and point.found:
                rough, mode = point, "point"
        path = Path(rough.t, rough.x, rough.y, search.node_point)
        status = str(rough.status).rsplit(".", 1)[-1].lower()
        guess = guess_from_path(scenario, times, path.t, path.x, path.y, search.node_point) if rough.found else None
        wall, cpu = clock.read()
        return Stage1Report(status, wall, cpu, rough.expanded, path, mode=mode, hold=not search.check_wait), guess

    def _optimize(
        self, scenario: Scenario, first: OcpSettings, times: FloatArray, guess: Guess, stage1: Stage1Report, total: _Clock,
        deadline: float | None, warm: bool = False,
    ) -> PlanResult:
        """Stage 2 with ``first`` and its fallback chain on the nodes ``times``, then the verifier."""
        clock = _Clock()
        positions = scenario.obstacle_positions(times)
        distances = required_distances(scenario, times, first, positions)
        terminal = terminal_requirements(scenario, first) if first.terminal_safety > 0 else None
        conflict = first_conflict(scenario, times, positions, None if terminal is None else terminal[0], first.terminal_safety)
        if conflict is not None:
            wall, cpu = clock.read()
            proof = Stage2Report("infeasible", wall, first.solver, "warm" if warm else self.settings.init, return_status=conflict, cpu_s=cpu, elements=first.elements)
            return PlanResult(PlanStatus.INFEASIBLE, stage1, proof, None, None, *total.read())
        # Room kept for the verifier and the result after the solver returns.
        solver_deadline = None if deadline is None else deadline - VERIFY_RESERVE_S
        build_time = solve_time = 0.0
        solution, ran_out, attempt, solved_by = None, False, 0, first
        stalled: list[str] = []
        # A warm start tries the first solver alone: the fallbacks belong to the plan that follows.
        for attempt, ocp in enumerate(first.attempts()[:1] if warm else first.attempts(), start=1):
            shape = replace(ProblemShape.of(scenario, ocp), warm=warm)
            if solver_deadline is not None:
                cap = self._fitting_cap(shape, solver_deadline - time.perf_counter())
                if cap is None:
                    ran_out = True
                    break
                shape = replace(shape, max_iterations=cap)
            def call(problem: TrajectoryProblem, ocp: OcpSettings = ocp) -> OcpSolution:
                return problem.solve(scenario, ocp, guess, positions, distances, solver_deadline, terminal)

            limit = self._stall_limit(shape, solver_deadline)
            returned, built_s, worker_cpu = self._watched_solve(shape, limit, call)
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
            self._learn_rate(shape, solution)
            solve_time += solution.time_s
            if solution.converged:
                break
            if solver_deadline is not None and time.perf_counter() >= solver_deadline - self._rate(shape):
                ran_out = True
                break
        wall, cpu = clock.read()
        init = "warm" if warm else self.settings.init
        if solution is None:
            if not stalled:
                skipped = Stage2Report("skipped", wall, first.solver, init, cpu_s=cpu, elements=first.elements)
                return PlanResult(PlanStatus.DEADLINE, stage1, skipped, None, None, *total.read())
            lost = Stage2Report(
                "stalled", wall, first.solver, init, return_status="; ".join(stalled) + " (its thread was left to it)",
                build_time_s=build_time, cpu_s=cpu, attempts=attempt, elements=first.elements,
            )
            return PlanResult(PlanStatus.DEADLINE if ran_out else PlanStatus.NLP_FAILED, stage1, lost, None, None, *total.read())
        stage2 = Stage2Report(
            "converged" if solution.converged else "not_converged", wall, solved_by.solver, init,
            iterations=solution.iterations, cost=solution.cost, return_status=solution.return_status,
            solve_time_s=solve_time, build_time_s=build_time, cpu_s=cpu, attempts=attempt, elements=first.elements,
        )
        states, controls = solution.states, solution.controls
        goal = scenario.goal
        x, y, theta, v, phi = states.T
        trajectory = Trajectory(
            times, x, y, theta, v, phi,
            a=np.append(controls[:, 0], goal.a), omega=np.append(controls[:, 1], goal.omega),
            wheelbase=scenario.vehicle.wheelbase, scheme=solved_by.scheme, substeps=solved_by.substeps_for(scenario),
        )
        verification = verify(scenario, times, states, controls, require_in_map=first.keep_in_map, terminal_safety=first.terminal_safety)
        if not solution.converged:
            status = PlanStatus.DEADLINE if ran_out else PlanStatus.NLP_FAILED
        elif not verification.passed:
            status = PlanStatus.VERIFICATION_FAILED
        else:
            status = PlanStatus.SUCCESS
        return PlanResult(status, stage1, stage2, trajectory, verification, *total.read(), duals=solution.duals)

    # --- solving on a watched thread -------------------------------------------------------

    def _watched_solve(
        self, shape: ProblemShape, wait_s: float, call: Callable[[TrajectoryProblem], OcpSolution]
    ) -> tuple[OcpSolution | None, float, float]:
        """Runs ``call`` on a solver of ``shape`` in a worker thread and waits at most ``wait_s``.
        Returns the solution (None if the solver had not returned), the time spent building the
        solver and the worker's CPU time. fatrop's search-direction loop has no exit of its own
        (a fuzzed 3600 s horizon never left it); a solver that does not return is left to its
        thread, which gives it back to the pool if it ever does, and the plan goes on without it.
        That thread drops to the lowest CPU priority and retires once its solve returns.

        The Riccati solver runs on the calling thread instead: it checks its iteration cap and its
        deadline itself, so it cannot stall, and the hand-over to a worker thread and back cost
        about 0.3 ms of a warm re-solve's 3.5 at N_obs = 10."""
        problem, built_s = self._checkout(shape)
        if shape.solver == "riccati":
            try:
                return call(problem), built_s, 0.0
            finally:
                self._give_back(shape, problem)
        outcome: dict[str, Any] = {}
        finished = threading.Event()
        # Decides, between the waiter giving up and the worker returning, which came first.
        verdict = threading.Lock()

        def work() -> bool:
            outcome["thread"] = threading.get_native_id()
            started = time.thread_time()
            try:
                outcome["solution"] = call(problem)
            except BaseException as err:  # handed to the waiting thread, which raises it
                outcome["error"] = err
            finally:
                outcome["cpu"] = time.thread_time() - started
                self._give_back(shape, problem)
            with verdict:
                outcome["returned"] = True
                return not outcome.get("demoted", False)

        _SolverThread.run_soon(work, finished.set)
        if not finished.wait(wait_s):
            with verdict:
                if not outcome.get("returned") and "thread" in outcome:
                    # A solver that does not return spins: keep it off the cores other work needs.
                    outcome["demoted"] = _demote(outcome["thread"])
            return None, built_s, 0.0
        if "error" in outcome:
            raise outcome["error"]
        solution: OcpSolution = outcome["solution"]
        return solution, built_s, float(outcome["cpu"])

    def _stall_limit(self, shape: ProblemShape, solver_deadline: float | None) -> float:
        """How long a solve may take before it counts as stalled: four times its iteration cap at
        the learnt time per iteration, and at least a second, so that a solve that merely runs late
        keeps its solver and its result; with a deadline, until the deadline and
        :data:`STALL_GRACE_PAST_DEADLINE_S` more, so that the plan keeps its budget. A solve that has
        not returned by then is left to its thread."""
        if solver_deadline is None:
            return max(STALL_FLOOR_S, 4 * shape.max_iterations * self._rate(shape))
        return max(0.0, solver_deadline - time.perf_counter()) + STALL_GRACE_PAST_DEADLINE_S

    # --- fitting solves into a deadline ---------------------------------------------------

    @staticmethod
    def _caps(shape: ProblemShape) -> list[int]:
        return [cap for cap in DEADLINE_CAPS if cap < shape.max_iterations] + [shape.max_iterations]

    def _fitting_cap(self, shape: ProblemShape, seconds: float) -> int | None:
        """The iteration cap for a solve that must end within ``seconds``: for fatrop the largest
        cap of the ladder that fits at the learnt time per iteration (with a safety factor), for
        IPOPT its own cap (the stop callback ends it in time)."""
        rate = self._rate(shape) * RATE_SAFETY
        if shape.solver != "fatrop":
            return shape.max_iterations if seconds > rate else None
        fitting = [cap for cap in self._caps(shape) if cap * rate <= seconds]
        return fitting[-1] if fitting else None

    def _rate_key(self, shape: ProblemShape) -> ProblemShape:
        return replace(shape, max_iterations=0)

    def _rate(self, shape: ProblemShape) -> float:
        with self._lock:
            known = self._rates.get(self._rate_key(shape))
        if known is not None:
            return known
        # Before any solve: a per-iteration time above what fatrop and IPOPT take here.
        per_obstacle = 6e-5 if shape.solver == "fatrop" else 2.5e-4
        rows = shape.discs * (shape.obstacles + shape.terminal_samples * shape.obstacles / shape.elements)
        return (3e-4 + per_obstacle * rows) * shape.elements / 80

    def _learn_rate(self, shape: ProblemShape, solution: OcpSolution) -> None:
        # A solve's fixed cost (setting parameters, the first evaluations) divided by a handful of
        # iterations overstates the time per iteration, and one such figure would keep every cap
        # from fitting for many plans after it.
        if solution.iterations < LEARN_MIN_ITERATIONS:
            return
        observed = solution.time_s / solution.iterations
        key = self._rate_key(shape)
        with self._lock:
            previous = self._rates.get(key)
            self._rates[key] = observed if previous is None else max(observed, 0.8 * previous + 0.2 * observed)


# fatrop cannot be interrupted, so a deadline picks one of these iteration caps (each its own
# solver, built by Planner.prepare) from the learnt time per iteration.
DEADLINE_CAPS = (10, 20, 40, 80, 160)
RATE_SAFETY = 1.3
LEARN_MIN_ITERATIONS = 5
VERIFY_RESERVE_S = 0.002
STALL_FLOOR_S = 1.0
STALL_GRACE_PAST_DEADLINE_S = 0.001


class _SolverThread:
    """A thread that runs solves handed to it, one at a time. The threads are shared by every
    planner and kept between solves: a fresh thread per solve cost about 1 ms of a 17 ms plan."""

    _idle: list[_SolverThread] = []
    _lock = threading.Lock()

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue[tuple[Callable[[], bool], Callable[[], None]]] = queue.SimpleQueue()
        threading.Thread(target=self._serve, name="fsto-solver", daemon=True).start()

    @classmethod
    def run_soon(cls, job: Callable[[], bool], then: Callable[[], None]) -> None:
        """Runs ``job`` on an idle thread, or a new one when all are busy (or stuck), and ``then``
        once the thread is idle again, so that a caller woken by ``then`` finds it idle. A job
        that returns False retires its thread instead (see :func:`_demote`)."""
        with cls._lock:
            thread = cls._idle.pop() if cls._idle else None
        (thread or cls())._jobs.put((job, then))

    def _serve(self) -> None:
        while True:
            job, then = self._jobs.get()
            keep = job()
            if keep:
                with self._lock:
                    self._idle.append(self)
            then()
            if not keep:
                return


# The niceness a stalled solver's thread gets: it then runs only on CPU time nothing else wants.
STALLED_NICENESS = 19


def _demote(native_id: int) -> bool:
    """Gives the thread ``native_id`` the lowest CPU priority, where the OS allows it (Linux
    schedules threads apart, so this touches that thread alone). An unprivileged process cannot
    raise a priority again, so a demoted thread never rejoins the pool. Returns whether it took."""
    try:
        os.setpriority(os.PRIO_PROCESS, native_id, STALLED_NICENESS)
    except (AttributeError, OSError):
        return False
    return True


class _Clock:
    """Wall time and CPU time since creation: this thread's (it runs the Rust search), plus what
    :meth:`add_cpu` counts for the solver's worker thread."""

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
