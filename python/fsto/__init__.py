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
    rasterize,
    search,
)
from fsto.errors import FstoError, GridTooLargeError, InvalidInputError, StartBlockedError
from fsto.model import (
    Bezier,
    ConstantVelocity,
    MapBounds,
    Obstacle,
    Samples,
    Scenario,
    ScenarioError,
    State,
    Vehicle,
    Waypoints,
)

__all__ = [
    "Bezier",
    "ConstantVelocity",
    "MapBounds",
    "Obstacle",
    "Samples",
    "Scenario",
    "ScenarioError",
    "State",
    "Vehicle",
    "Waypoints",
    "DEFAULT_GOAL_WEIGHT",
    "DEFAULT_MAX_MEMORY_BYTES",
    "FstoError",
    "Grid",
    "GridTooLargeError",
    "InvalidInputError",
    "MoveSet",
    "Occupancy",
    "SearchResult",
    "SearchStatus",
    "StartBlockedError",
    "rasterize",
    "search",
]
