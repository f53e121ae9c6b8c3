"""Solves that may not return: each CasADi solve runs on a shared worker thread, and a plan waits
for it only so long. fatrop's search-direction loop has no exit of its own; a solver that does not
return in time is left to its thread, which drops to the lowest CPU priority and, if the solve
ever returns, gives the solver back to the pool and retires. The Riccati solver checks its
iteration cap and deadline itself, so it runs on the calling thread."""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any, ClassVar

from fsto.errors import SolverError
from fsto.ocp import OcpSolution, ProblemShape, TrajectoryProblem
from fsto.planner.pool import SolverPool

# How long a solve may run without a deadline before it counts as stalled: this many times its
# iteration cap at the learnt time per iteration, and at least STALL_FLOOR_S; with a deadline,
# until the deadline and STALL_GRACE_S more, so that the plan keeps its budget.
STALL_CAP_FACTOR = 4
STALL_FLOOR_S = 1.0
STALL_GRACE_S = 0.001
# The niceness a stalled solver's thread gets: it then runs only on CPU time nothing else wants.
STALLED_NICENESS = 19
# The most threads left running solves that did not return: each holds its solver's memory and
# spins on a core. Past this, a CasADi solve is refused with a SolverError instead of started.
MAX_STALLED_THREADS = 8


def stall_limit(pool: SolverPool, shape: ProblemShape, solver_deadline: float | None) -> float:
    """How long a solve of ``shape`` may take before the plan goes on without it."""
    if solver_deadline is None:
        return max(STALL_FLOOR_S, STALL_CAP_FACTOR * shape.max_iterations * pool.rate(shape))
    return max(0.0, solver_deadline - time.perf_counter()) + STALL_GRACE_S


def watched_solve(
    pool: SolverPool, shape: ProblemShape, wait_s: float, call: Callable[[TrajectoryProblem], OcpSolution]
) -> tuple[OcpSolution | None, float, float]:
    """Runs ``call`` on a solver of ``shape`` from ``pool``, on a worker thread, and waits at most
    ``wait_s``. Returns the solution (None if the solver had not returned), the seconds spent
    building the solver and the worker's CPU time."""
    if shape.solver != "riccati" and _SolverThread.stalled >= MAX_STALLED_THREADS:
        raise SolverError(
            f"{_SolverThread.stalled} {shape.solver} solves have not returned and still hold their threads (at most "
            f"{MAX_STALLED_THREADS}); plan with the default Riccati solver and fatrop's default settings, or restart the process"
        )
    problem, built_s = pool.checkout(shape)
    if shape.solver == "riccati":
        try:
            return call(problem), built_s, 0.0
        finally:
            pool.give_back(shape, problem)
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
            pool.give_back(shape, problem)
        with verdict:
            outcome["returned"] = True
            if outcome.get("stalled"):
                _SolverThread.count_stalled(-1)
            return not outcome.get("demoted", False)

    _SolverThread.run_soon(work, finished.set)
    if not finished.wait(wait_s):
        with verdict:
            if not outcome.get("returned"):
                outcome["stalled"] = True
                _SolverThread.count_stalled(1)
                if "thread" in outcome:
                    # A solver that does not return spins: keep it off the cores other work needs.
                    outcome["demoted"] = _demote(outcome["thread"])
        return None, built_s, 0.0
    if "error" in outcome:
        raise outcome["error"]
    solution: OcpSolution = outcome["solution"]
    return solution, built_s, float(outcome["cpu"])


class _SolverThread:
    """A thread that runs solves handed to it, one at a time. The threads are shared by every
    planner and kept between solves, since starting one per solve costs a millisecond."""

    _idle: ClassVar[list[_SolverThread]] = []
    _lock = threading.Lock()
    # Solves whose plan stopped waiting for them and that have not returned yet.
    stalled: ClassVar[int] = 0

    @classmethod
    def count_stalled(cls, change: int) -> None:
        with cls._lock:
            cls.stalled += change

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


def _demote(native_id: int) -> bool:
    """Gives the thread ``native_id`` the lowest CPU priority, where the OS allows it (Linux
    schedules threads apart, so this touches that thread alone). An unprivileged process cannot
    raise a priority again, so a demoted thread never rejoins the pool. Returns whether it took."""
    try:
        os.setpriority(os.PRIO_PROCESS, native_id, STALLED_NICENESS)
    except (AttributeError, OSError):
        return False
    return True
