"""The planner: its strategy as data (:mod:`~fsto.planner.strategy`), the pipeline that runs it
(:mod:`~fsto.planner.pipeline`), the solvers it keeps (:mod:`~fsto.planner.pool`) and the watch
over solves that may not return (:mod:`~fsto.planner.watchdog`)."""

from fsto.planner.pipeline import Planner, plan
from fsto.planner.strategy import Attempt, PlannerSettings, Rough, When

__all__ = ["Attempt", "Planner", "PlannerSettings", "Rough", "When", "plan"]
