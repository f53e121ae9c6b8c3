"""fsto: first search, then optimize. Real-time trajectory planning for a car-like AGV among
moving obstacles whose future paths are known."""

from fsto._core import (
    DEFAULT_GOAL_WEIGHT,
    DEFAULT_MAX_MEMORY_BYTES,
    Grid,
    MoveSet,
    Occupancy,
    SearchResult,
    SearchStatus,
    __version__,
    rasterize,
    search,
)
from fsto.allocator import tune_allocator
from fsto.errors import FstoError, GridTooLargeError, InvalidInputError, OutputError, PlanningFailedError, SolverError, StartBlockedError
from fsto.geometry import OccupancyMap, Polygon, StaticGeometry
from fsto.model import (
    Bezier,
    ConstantVelocity,
    MapBounds,
    Obstacle,
    Samples,
    Scenario,
    ScenarioError,
    Shifted,
    State,
    Vehicle,
    Waypoints,
)
from fsto.ocp import OcpSettings
from fsto.planner import Planner, PlannerSettings, plan
from fsto.replan import Cycle, PredictionNoise, Replanner, ReplanSettings, Simulation
from fsto.result import GoalReport, Path, PlanResult, PlanStatus, Stage1Report, Stage1Status, Stage2Report, Stage2Status, Trajectory
from fsto.rough import SearchSettings
from fsto.verify import Tolerances, Verification, verify

__all__ = [
    "DEFAULT_GOAL_WEIGHT",
    "DEFAULT_MAX_MEMORY_BYTES",
    "Bezier",
    "ConstantVelocity",
    "Cycle",
    "FstoError",
    "GoalReport",
    "Grid",
    "GridTooLargeError",
    "InvalidInputError",
    "MapBounds",
    "MoveSet",
    "Obstacle",
    "Occupancy",
    "OccupancyMap",
    "OcpSettings",
    "OutputError",
    "Path",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "PlannerSettings",
    "PlanningFailedError",
    "Polygon",
    "PredictionNoise",
    "ReplanSettings",
    "Replanner",
    "Samples",
    "Scenario",
    "ScenarioError",
    "SearchResult",
    "SearchSettings",
    "SearchStatus",
    "Shifted",
    "Simulation",
    "SolverError",
    "Stage1Report",
    "Stage1Status",
    "Stage2Report",
    "Stage2Status",
    "StartBlockedError",
    "State",
    "StaticGeometry",
    "Tolerances",
    "Trajectory",
    "Vehicle",
    "Verification",
    "Waypoints",
    "__version__",
    "plan",
    "rasterize",
    "search",
    "tune_allocator",
    "verify",
]
