"""The solvers a planner keeps, one per problem shape and concurrent user, and what it learns of
their speed: the time per iteration, from which a deadline picks the iteration cap that fits."""

from __future__ import annotations

import threading
from dataclasses import replace

from fsto.ocp import ProblemShape, TrajectoryProblem

# CasADi's symbolic core is not thread-safe: one solver is built at a time.
_BUILD_LOCK = threading.Lock()

# fatrop cannot be interrupted, so a deadline picks one of these iteration caps (each its own
# solver, built by Planner.prepare) from the learnt time per iteration, padded by RATE_SAFETY.
DEADLINE_CAPS = (10, 20, 40, 80, 160)
RATE_SAFETY = 1.3
# Solves of fewer iterations teach no rate: their fixed cost would overstate it.
LEARN_MIN_ITERATIONS = 5


class SolverPool:
    """Idle solvers by shape: a plan borrows one, or builds one when all are busy, and gives it
    back afterwards, so that threads that come and go (thread pools) reuse the same solvers."""

    def __init__(self) -> None:
        self._idle: dict[ProblemShape, list[TrajectoryProblem]] = {}
        self._rates: dict[ProblemShape, float] = {}
        self._lock = threading.Lock()

    def count(self, shape: ProblemShape) -> int:
        """How many solvers of ``shape`` are idle."""
        with self._lock:
            return len(self._idle.get(shape, []))

    def checkout(self, shape: ProblemShape) -> tuple[TrajectoryProblem, float]:
        """An idle solver of ``shape``, or a new one; and the seconds spent building it."""
        with self._lock:
            idle = self._idle.setdefault(shape, [])
            problem = idle.pop() if idle else None
        if problem is not None:
            return problem, 0.0
        with _BUILD_LOCK:
            problem = TrajectoryProblem(shape)
        return problem, problem.build_time_s

    def give_back(self, shape: ProblemShape, problem: TrajectoryProblem) -> None:
        with self._lock:
            self._idle.setdefault(shape, []).append(problem)

    # --- the time per iteration and the caps that fit a deadline ---------------------------

    @staticmethod
    def caps(shape: ProblemShape) -> list[int]:
        """The iteration caps a deadline may pick for ``shape``'s solver, its own last."""
        return [cap for cap in DEADLINE_CAPS if cap < shape.max_iterations] + [shape.max_iterations]

    def fitting_cap(self, shape: ProblemShape, seconds: float) -> int | None:
        """The iteration cap for a solve that must end within ``seconds``: for fatrop the largest
        cap that fits at the learnt time per iteration (with a safety factor), for the others,
        which stop at a deadline themselves, their own cap; None when not even one iteration fits."""
        rate = self.rate(shape) * RATE_SAFETY
        if shape.solver != "fatrop":
            return shape.max_iterations if seconds > rate else None
        fitting = [cap for cap in self.caps(shape) if cap * rate <= seconds]
        return fitting[-1] if fitting else None

    @staticmethod
    def _rate_key(shape: ProblemShape) -> ProblemShape:
        return replace(shape, max_iterations=0)

    def rate(self, shape: ProblemShape) -> float:
        """The learnt seconds per iteration of ``shape``'s solver; before any solve, a figure above
        what fatrop and IPOPT take on this kind of machine."""
        with self._lock:
            known = self._rates.get(self._rate_key(shape))
        if known is not None:
            return known
        per_obstacle = 6e-5 if shape.solver == "fatrop" else 2.5e-4
        rows = shape.discs * (shape.obstacles + shape.terminal_samples * shape.obstacles / shape.elements)
        return (3e-4 + per_obstacle * rows) * shape.elements / 80

    def learn(self, shape: ProblemShape, iterations: int, seconds: float) -> None:
        """Records a solve of ``iterations`` in ``seconds``: the rate follows the slowest recent
        solves (a running blend that never drops below the latest)."""
        if iterations < LEARN_MIN_ITERATIONS:
            return
        observed = seconds / iterations
        key = self._rate_key(shape)
        with self._lock:
            previous = self._rates.get(key)
            self._rates[key] = observed if previous is None else max(observed, 0.8 * previous + 0.2 * observed)
