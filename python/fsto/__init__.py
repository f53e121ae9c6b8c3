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

__all__ = [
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
