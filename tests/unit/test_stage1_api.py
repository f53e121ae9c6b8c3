"""Bad input gets a clear exception; any numeric array-like input works; the stub matches."""

import subprocess
import sys
import threading

import numpy as np
import pytest

import fsto

PAPER = (0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0)
FORWARD = fsto.MoveSet.forward()
TIMES = np.linspace(0.0, 40.0, 81)


def moving_obstacles() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.stack([np.linspace(30.0, 5.0, 81), np.linspace(10.0, 35.0, 81)])
    y = np.stack([np.full(81, 3.0), 5.0 + 4.0 * np.sin(TIMES / 6.0)])
    return x, y, np.array([0.8, 0.6])


def paper_occupancy() -> fsto.Occupancy:
    x, y, r = moving_obstacles()
    return fsto.rasterize(fsto.Grid(*PAPER), TIMES, x, y, r, ego_radius=2.0, moves=FORWARD)


@pytest.mark.parametrize(
    ("bounds", "field"),
    [
        ((0.0, 0.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0), "x: range is empty or inverted"),
        ((5.0, 0.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0), "x: range is empty or inverted"),
        ((0.0, 40.0, 0.0, 10.0, 0.0, 1.0, 1.0, 1.0), "horizon: must be > 0"),
        ((0.0, 40.0, 0.0, 10.0, 40.0, 0.0, 1.0, 1.0), "x: must be > 0"),
        ((0.0, 40.0, 0.0, 10.0, 40.0, 1.0, -1.0, 1.0), "y: must be > 0"),
        ((0.0, float("nan"), 0.0, 10.0, 40.0, 1.0, 1.0, 1.0), "x: must be a finite number"),
        ((0.0, 40.0, 0.0, 10.0, float("inf"), 1.0, 1.0, 1.0), "horizon: must be a finite number"),
    ],
)
def test_bad_grids_are_rejected(bounds: tuple[float, ...], field: str) -> None:
    with pytest.raises(fsto.InvalidInputError, match=field):
        fsto.Grid(*bounds)


def test_memory_limit_gives_a_clear_error() -> None:
    with pytest.raises(fsto.GridTooLargeError, match="coarser resolution or raise max_memory_bytes"):
        fsto.Grid(0.0, 400.0, 0.0, 100.0, 400.0, 0.05, 0.05, 0.05)
    with pytest.raises(fsto.GridTooLargeError):
        fsto.Grid(*PAPER, max_memory_bytes=1000)
    # 41 x 11 x 41 nodes: a word of occupancy bits and one of reach bits per row, 10 bytes of search
    # state per node, and 8 bytes per cell of the cost-to-go table: per layer 41 columns with 2 border
    # columns on each side and a lead column, each of 11 cells and 2 border cells.
    assert fsto.Grid(*PAPER).memory_bytes == 2 * 11 * 41 * 8 + 41 * 11 * 41 * 10 + 46 * 13 * 41 * 8


def test_paper_grid_shape() -> None:
    grid = fsto.Grid(*PAPER)
    assert (grid.nx, grid.ny, grid.nt) == (41, 11, 41)
    assert grid.xs()[-1] == 40.0 and grid.ts()[1] == 1.0
    assert fsto.MoveSet.forward().steps == [(1, -1), (1, 1), (1, 0), (0, 0)]
    assert len(fsto.MoveSet.omni().steps) == 9


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"x": "nan"}, "obstacle x: must be finite"),
        ({"y": "inf"}, "obstacle y: must be finite"),
        ({"radii": [-0.5, 0.6]}, r"radii\[0\] must be finite and >= 0"),
        ({"times": np.r_[TIMES[:-1], 39.0]}, "times: must be strictly increasing"),
        ({"x": "short"}, "must both have shape"),
        ({"radii": [0.8]}, "must both have shape"),
        ({"times": TIMES[None, :]}, "times: must be a 1-D array"),
        ({"ego_radius": -1.0}, "ego_radius: must be >= 0"),
        ({"mode": "exact"}, "mode: must be 'swept' or 'point'"),
    ],
)
def test_bad_obstacles_are_rejected(change: dict[str, object], message: str) -> None:
    x, y, r = moving_obstacles()
    args: dict[str, object] = {"times": TIMES, "x": x, "y": y, "radii": r, "ego_radius": 2.0, "mode": "swept"}
    for key, value in change.items():
        if isinstance(value, str) and value in ("nan", "inf"):
            bad = np.array(args[key], dtype=float)
            bad[1, 7] = float(value)  # type: ignore[arg-type]
            value = bad
        elif isinstance(value, str) and value == "short":
            value = x[:, :-1]
        args[key] = value
    with pytest.raises(fsto.InvalidInputError, match=message):
        fsto.rasterize(
            fsto.Grid(*PAPER),
            args["times"],
            args["x"],
            args["y"],
            args["radii"],
            ego_radius=args["ego_radius"],  # type: ignore[arg-type]
            moves=FORWARD,
            mode=args["mode"],  # type: ignore[arg-type]
        )


def test_bad_search_input_is_rejected() -> None:
    occupancy = paper_occupancy()
    with pytest.raises(fsto.InvalidInputError, match=r"start: .* outside the grid"):
        fsto.search(occupancy, FORWARD, (-1.0, 5.0), (40.0, 5.0))
    with pytest.raises(fsto.InvalidInputError, match="goal: must be a finite number"):
        fsto.search(occupancy, FORWARD, (0.0, 5.0), (40.0, float("nan")))
    with pytest.raises(fsto.InvalidInputError, match="goal_weight: must be >= 0"):
        fsto.search(occupancy, FORWARD, (0.0, 5.0), (40.0, 5.0), goal_weight=-1.0)
    with pytest.raises(fsto.InvalidInputError, match="rasterize with the same move set"):
        fsto.search(occupancy, fsto.MoveSet([(2, 0), (0, 0)]), (0.0, 5.0), (40.0, 5.0))
    with pytest.raises(fsto.InvalidInputError, match="listed twice"):
        fsto.MoveSet([(1, 0), (1, 0)])
    with pytest.raises(fsto.InvalidInputError, match=r"node: .* outside the grid"):
        occupancy.is_occupied(41, 0, 0)
    blocked = fsto.rasterize(fsto.Grid(*PAPER), [0.0], [[1.0]], [[5.0]], [0.5], ego_radius=2.0, moves=FORWARD)
    with pytest.raises(fsto.StartBlockedError, match="t=0 is occupied"):
        fsto.search(blocked, FORWARD, (0.0, 5.0), (40.0, 5.0))
    assert issubclass(fsto.StartBlockedError, ValueError) and issubclass(fsto.GridTooLargeError, fsto.FstoError)


def test_occupancy_reachable_from_a_start() -> None:
    x, y, r = moving_obstacles()
    grid = fsto.Grid(*PAPER)
    reachable = fsto.rasterize(grid, TIMES, x, y, r, ego_radius=2.0, moves=FORWARD, reachable_from=(0.2, 4.9))
    assert reachable.reachable_from == (0.0, 5.0)
    assert "reachable_from=(0, 5)" in repr(reachable)
    whole = paper_occupancy()
    within, occupied = reachable.to_numpy(), whole.to_numpy()
    # At layer k the forward moves reach x <= k and |y - 5| <= k.
    k, j, i = np.indices(within.shape)
    inside = (i <= k) & (np.abs(j - 5) <= k)
    assert (within[inside] == occupied[inside]).all() and within[~inside].all()
    assert fsto.search(reachable, FORWARD, (0.0, 5.0), (40.0, 5.0)).cost == fsto.search(whole, FORWARD, (0.0, 5.0), (40.0, 5.0)).cost
    with pytest.raises(fsto.InvalidInputError, match=r"start: .*only for paths from \(0, 5\).*or the whole grid"):
        fsto.search(reachable, FORWARD, (1.0, 5.0), (40.0, 5.0))
    with pytest.raises(fsto.InvalidInputError, match=r"start: .*may leave"):
        fsto.search(reachable, fsto.MoveSet.omni(), (0.0, 5.0), (40.0, 5.0))
    for bad in ((-1.0, 5.0), (0.0, float("nan"))):
        with pytest.raises(fsto.InvalidInputError, match=r"reachable_from: .* outside the grid"):
            fsto.rasterize(grid, TIMES, x, y, r, ego_radius=2.0, moves=FORWARD, reachable_from=bad)


def test_any_numeric_layout_gives_the_same_occupancy() -> None:
    x, y, r = moving_obstacles()
    grid = fsto.Grid(*PAPER)
    expected = paper_occupancy().to_numpy()
    # Fortran order, a strided view, integer dtypes and plain lists.
    wide_x = np.zeros((2, 162))
    wide_x[:, ::2] = x
    variants = [
        (TIMES.astype(np.float32), np.asfortranarray(x), y.tolist(), r.tolist()),
        (TIMES, wide_x[:, ::2], y.T.copy().T, r.astype(np.float32).astype(np.float64)),
    ]
    for times, xs, ys, radii in variants:
        got = fsto.rasterize(grid, times, xs, ys, radii, ego_radius=2.0, moves=FORWARD).to_numpy()
        assert (got == expected).all()
    static = fsto.rasterize(grid, [0], [[20]], np.array([[5]], dtype=np.int32), [1], ego_radius=2, moves=FORWARD)
    assert static.is_occupied(20, 5, 17) and not static.is_occupied(20, 0, 17)


def test_no_obstacles_and_expansion_limit() -> None:
    grid = fsto.Grid(*PAPER)
    empty = fsto.rasterize(grid, [0.0], np.empty((0, 1)), np.empty((0, 1)), [], ego_radius=2.0, moves=FORWARD)
    assert empty.count_occupied() == 0
    result = fsto.search(empty, FORWARD, (0.0, 5.0), (40.0, 5.0))
    assert result.found and result.cost == pytest.approx(40.0) and result.expanded == 41
    limited = fsto.search(empty, FORWARD, (0.0, 5.0), (40.0, 5.0), max_expansions=10)
    assert limited.status == fsto.SearchStatus.EXPANSION_LIMIT and not limited.found and len(limited.x) == 0


def test_threads_share_an_occupancy() -> None:
    occupancy = paper_occupancy()
    goals = [(40.0, y) for y in np.linspace(0.0, 10.0, 16)]
    sequential = [fsto.search(occupancy, FORWARD, (0.0, 5.0), goal).cost for goal in goals]
    results: dict[int, float] = {}

    def work(index: int) -> None:
        for _ in range(20):
            results[index] = fsto.search(occupancy, FORWARD, (0.0, 5.0), goals[index]).cost

    threads = [threading.Thread(target=work, args=(n,)) for n in range(len(goals))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert [results[n] for n in range(len(goals))] == sequential


@pytest.mark.slow
def test_stub_matches_the_compiled_module() -> None:
    run = subprocess.run([sys.executable, "-m", "mypy.stubtest", "fsto._core"], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stdout + run.stderr


@pytest.mark.slow
def test_package_type_checks_strictly() -> None:
    root = __import__("pathlib").Path(__file__).parents[2]
    run = subprocess.run([sys.executable, "-m", "mypy"], cwd=root, capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
