"""fsto's compiled core, in Rust: Stage 1 (the x-y-t grid, its swept-circle occupancy and the 3D
A*), Stage 2 (the optimal control problem and its Riccati interior-point solver) and the motion of
held controls that the verifier checks Stage 2 against."""

from collections.abc import Sequence
from typing import ClassVar, Literal, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "DEFAULT_GOAL_WEIGHT",
    "DEFAULT_MAX_MEMORY_BYTES",
    "Grid",
    "MoveSet",
    "Occupancy",
    "SearchResult",
    "SearchStatus",
    "SolverDuals",
    "SolverStatus",
    "Stage2Options",
    "Stage2Problem",
    "Stage2Solution",
    "StaticLayer",
    "StaticPieces",
    "__version__",
    "element_ends",
    "node_gaps",
    "rasterize",
    "rasterize_static",
    "replay",
    "sample_times",
    "search",
]

__version__: str
DEFAULT_MAX_MEMORY_BYTES: int
DEFAULT_GOAL_WEIGHT: float

@final
class Grid:
    def __new__(
        cls,
        x_min: float,
        x_max: float,
        y_min: float,
        y_max: float,
        horizon: float,
        dx: float,
        dy: float,
        dt: float,
        *,
        max_memory_bytes: int = ...,
    ) -> Grid: ...
    @property
    def nx(self) -> int: ...
    @property
    def ny(self) -> int: ...
    @property
    def nt(self) -> int: ...
    @property
    def dx(self) -> float: ...
    @property
    def dy(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def x_min(self) -> float: ...
    @property
    def x_max(self) -> float: ...
    @property
    def y_min(self) -> float: ...
    @property
    def y_max(self) -> float: ...
    @property
    def horizon(self) -> float: ...
    @property
    def nodes(self) -> int: ...
    @property
    def memory_bytes(self) -> int: ...
    def xs(self) -> npt.NDArray[np.float64]: ...
    def ys(self) -> npt.NDArray[np.float64]: ...
    def ts(self) -> npt.NDArray[np.float64]: ...
    def __eq__(self, value: object, /) -> bool: ...

@final
class MoveSet:
    def __new__(cls, steps: list[tuple[int, int]]) -> MoveSet: ...
    @staticmethod
    def forward() -> MoveSet: ...
    @staticmethod
    def omni() -> MoveSet: ...
    @property
    def steps(self) -> list[tuple[int, int]]: ...
    def reach(self, grid: Grid) -> float: ...
    def __eq__(self, value: object, /) -> bool: ...

@final
class Occupancy:
    @property
    def grid(self) -> Grid: ...
    @property
    def swept_reach(self) -> float | None: ...
    @property
    def reachable_from(self) -> tuple[float, float] | None: ...
    def is_occupied(self, i: int, j: int, k: int) -> bool: ...
    def count_occupied(self) -> int: ...
    def to_numpy(self) -> npt.NDArray[np.bool_]: ...

@final
class SearchStatus:
    FOUND: ClassVar[SearchStatus]
    NO_PATH: ClassVar[SearchStatus]
    EXPANSION_LIMIT: ClassVar[SearchStatus]
    TIME_LIMIT: ClassVar[SearchStatus]
    def __eq__(self, value: object, /) -> bool: ...
    def __int__(self) -> int: ...

@final
class SearchResult:
    @property
    def status(self) -> SearchStatus: ...
    @property
    def found(self) -> bool: ...
    @property
    def t(self) -> npt.NDArray[np.float64]: ...
    @property
    def x(self) -> npt.NDArray[np.float64]: ...
    @property
    def y(self) -> npt.NDArray[np.float64]: ...
    @property
    def nodes(self) -> npt.NDArray[np.int64]: ...
    @property
    def cost(self) -> float: ...
    @property
    def expanded(self) -> int: ...
    @property
    def deepest_layer(self) -> int: ...
    @property
    def time_s(self) -> float: ...

@final
class SolverDuals: ...

def replay(
    t: npt.ArrayLike, start: npt.ArrayLike, controls: npt.ArrayLike, wheelbase: float, times: npt.ArrayLike
) -> npt.NDArray[np.float64]: ...
def element_ends(t: npt.ArrayLike, states: npt.ArrayLike, controls: npt.ArrayLike, wheelbase: float) -> npt.NDArray[np.float64]: ...
def sample_times(t: npt.ArrayLike, step: float, extra: npt.ArrayLike | None = None) -> npt.NDArray[np.float64]: ...
def rasterize(
    grid: Grid,
    times: npt.ArrayLike,
    obstacle_x: npt.ArrayLike,
    obstacle_y: npt.ArrayLike,
    radii: npt.ArrayLike,
    *,
    ego_radius: float,
    ego_offset: float = 0.0,
    moves: MoveSet,
    mode: str = "swept",
    reachable_from: tuple[float, float] | None = None,
    static_layer: StaticLayer | None = None,
) -> Occupancy: ...

@final
class StaticLayer:
    """Static geometry rasterized for the x-y nodes of a grid."""

    @property
    def growth(self) -> float: ...
    def count_occupied(self) -> int: ...

def rasterize_static(
    grid: Grid,
    vertices: npt.ArrayLike,
    counts: list[int],
    *,
    ego_radius: float,
    ego_offset: float = 0.0,
    moves: MoveSet,
    mode: str = "swept",
) -> StaticLayer: ...
def search(
    occupancy: Occupancy,
    moves: MoveSet,
    start: tuple[float, float],
    goal: tuple[float, float],
    *,
    goal_weight: float = ...,
    max_expansions: int | None = None,
    start_layer: int = 0,
    start_moves: Sequence[bool] | None = None,
    time_limit_s: float | None = None,
) -> SearchResult: ...
def node_gaps(
    x: npt.ArrayLike, y: npt.ArrayLike, positions: npt.ArrayLike, required: npt.ArrayLike, window: int = 0
) -> npt.NDArray[np.float64]: ...

@final
class StaticPieces:
    """A scene's convex pieces, their vertices one piece after another, as Stage 2 measures them."""

    def __new__(cls, vertices: npt.ArrayLike, counts: list[int]) -> StaticPieces: ...
    def __len__(self) -> int: ...
    def least_gaps(self, x: npt.ArrayLike, y: npt.ArrayLike, required: npt.ArrayLike, limit: float) -> npt.NDArray[np.float64]: ...

@final
class SolverStatus:
    """How a Stage 2 solve ended."""

    CONVERGED: ClassVar[SolverStatus]
    ACCEPTABLE: ClassVar[SolverStatus]
    MAX_ITERATIONS: ClassVar[SolverStatus]
    DEADLINE: ClassVar[SolverStatus]
    STALLED: ClassVar[SolverStatus]
    @property
    def value(self) -> str: ...
    @property
    def solved(self) -> bool: ...

@final
class Stage2Options:
    """The interior-point solver's options, by keyword (the core's ``Options`` documents each)."""

    def __new__(cls, **fields: float | int) -> Stage2Options: ...
    max_iterations: int
    tolerance: float
    mu_init: float
    dual_tolerance_factor: float
    acceptable_primal: float
    acceptable_complementarity: float
    acceptable_dual: float
    short_steps: int
    short_step: float
    barrier_error_factor: float
    barrier_linear: float
    barrier_superlinear: float
    fraction_to_boundary: float
    multiplier_spread: float
    damping_first: float
    damping_decrease: float
    damping_min: float
    damping_increase: float
    damping_max: float
    proximal: float
    terminal_curvature: float
    gamma_theta: float
    gamma_phi: float
    armijo: float
    switching_objective: float
    switching_infeasibility: float
    theta_max_factor: float
    theta_min_factor: float
    second_order_corrections: int
    correction_progress: float
    backtrack: float
    min_step: float
    bound_push: float
    slack_init: float
    slack_floor: float
    bound_multiplier_init: float
    warm_bound_push: float
    warm_floor: float
    warm_complementarity: float
    warm_active: float
    warm_active_floor: float
    warm_mu_infeasible: float

@final
class Stage2Solution:
    status: SolverStatus
    iterations: int
    cost: float
    states: npt.NDArray[np.float64]
    controls: npt.NDArray[np.float64]
    duals: SolverDuals

@final
class Stage2Problem:
    """Stage 2's problem as plain data, copied and checked once, solved as often as needed."""

    def __new__(
        cls,
        *,
        step: float,
        wheelbase: float,
        scheme: Literal["rk4", "euler"],
        substeps: int,
        start: tuple[float, float, float, float, float, float, float],
        target: tuple[float, float, float, float, float],
        v_max: float,
        phi_max: float,
        a_max: float,
        omega_max: float,
        disc_offsets: Sequence[float],
        centre_offset: float,
        map: tuple[float, float, float, float] | None,
        map_slacked: bool,
        positions: npt.ArrayLike,
        distances: npt.ArrayLike,
        terminal_positions: npt.ArrayLike,
        terminal_distances: npt.ArrayLike,
        regularization: float,
        slack_penalty: float | None,
        polygon_vertices: npt.ArrayLike | None = None,
        polygon_counts: list[int] = ...,
        polygon_distances: npt.ArrayLike | None = None,
        node_rows: npt.NDArray[np.bool_] | None = None,
        obstacle_keys: list[int] | None = None,
        polygon_keys: list[int] | None = None,
    ) -> Stage2Problem: ...
    @property
    def elements(self) -> int: ...
    def solve(
        self,
        states: npt.ArrayLike,
        controls: npt.ArrayLike,
        options: Stage2Options,
        *,
        time_limit_s: float | None = None,
        warm: tuple[SolverDuals, int] | None = None,
    ) -> Stage2Solution: ...
