"""Static geometry: convex polygons, occupancy-grid maps in ROS map_server's convention, and the
merged boxes every stage sees."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fsto import InvalidInputError, OccupancyMap, Polygon, ScenarioError, StaticGeometry
from fsto._core import StaticPieces
from fsto.map_file import save_map


def sampled_distance(vertices: np.ndarray, point: np.ndarray, samples: int = 4000) -> float:
    """The signed distance by brute force: the boundary sampled densely, the sign from the
    cross products of the edges (inside when left of every edge, counter-clockwise)."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    share = np.linspace(0.0, 1.0, samples)[:, None, None]
    boundary = (vertices[None] + share * edges[None]).reshape(-1, 2)
    distance = float(np.hypot(*(boundary - point).T).min())
    cross = edges[:, 0] * (point[1] - vertices[:, 1]) - edges[:, 1] * (point[0] - vertices[:, 0])
    return -distance if (cross >= 0).all() else distance


@st.composite
def convex_polygons(draw: st.DrawFn) -> np.ndarray:
    """Points on an ellipse at sorted distinct angles, in either orientation."""
    count = draw(st.integers(3, 9))
    angles = sorted({round(draw(st.floats(0, 2 * math.pi - 0.01)), 2) for _ in range(count)})
    if len(angles) < 3 or min(np.diff([*angles, angles[0] + 2 * math.pi])) < 0.05:
        angles = list(np.linspace(0, 2 * math.pi, count, endpoint=False))
    rx, ry = draw(st.floats(0.5, 5)), draw(st.floats(0.5, 5))
    points = np.column_stack([rx * np.cos(angles), ry * np.sin(angles)]) + draw(st.tuples(st.floats(-5, 5), st.floats(-5, 5)))
    return points[::-1] if draw(st.booleans()) else points


@settings(max_examples=60, deadline=None)
@given(convex_polygons(), st.lists(st.tuples(st.floats(-12, 12), st.floats(-12, 12)), min_size=1, max_size=6))
def test_the_distance_is_the_brute_force_signed_distance(vertices: np.ndarray, points: list[tuple[float, float]]) -> None:
    polygon = Polygon(vertices)
    exact = polygon.distance(np.array(points))
    for value, point in zip(exact, points):
        brute = sampled_distance(polygon.vertices, np.array(point))
        # Sampling overstates the distance to the boundary by at most half a sample spacing.
        assert value == pytest.approx(brute, abs=0.01)
        assert abs(value) <= abs(brute) + 1e-9


def test_a_polygon_is_kept_counter_clockwise_and_bad_outlines_are_refused() -> None:
    clockwise = Polygon([[0, 0], [0, 2], [3, 2], [3, 0]])
    assert clockwise.vertices.tolist() == [[3, 0], [3, 2], [0, 2], [0, 0]]
    assert clockwise.distance([[1.5, 1.0], [5.0, 1.0], [4.0, 3.0]]).tolist() == pytest.approx([-1.0, 2.0, math.sqrt(2)])
    for vertices, message in [
        ([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]], "not convex: the outline turns the other way at vertex 2"),
        ([[0, 0], [1, 0]], "from 3 to 64"),
        ([[0, 0], [1, 0], [2, 0]], "enclose no area"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "repeats vertex"),
        ([[0, 0], [1, math.nan], [0, 1]], "finite"),
        # A pentagram: every turn to the left, wound twice.
        ([[math.cos(a), math.sin(a)] for a in np.arange(5) * 4 * math.pi / 5], "wind round more than once"),
    ]:
        with pytest.raises(ScenarioError, match=message):
            Polygon(vertices)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 30), st.integers(1, 30), st.integers(0, 2**32 - 1), st.floats(0.05, 2.0))
def test_the_boxes_cover_exactly_the_occupied_cells(rows: int, columns: int, seed: int, resolution: float) -> None:
    cells = np.random.default_rng(seed).uniform(size=(rows, columns)) < 0.4
    grid = OccupancyMap(cells, resolution)
    covered = np.zeros((rows, columns), dtype=int)
    for x0, y0, x1, y1 in grid.boxes() / resolution:
        # Box corners in cells: columns [x0, x1), image rows from the top.
        covered[rows - round(y1) : rows - round(y0), round(x0) : round(x1)] += 1
    assert (covered == cells).all()  # every occupied cell in exactly one box, no free one in any


def test_a_turned_map_turns_its_boxes_about_the_origin() -> None:
    cells = np.zeros((2, 4), dtype=bool)
    cells[1, 0] = True  # the lower-left cell: [0, 1] x [0, 1]
    grid = OccupancyMap(cells, 1.0, (10.0, 5.0, math.pi / 2))
    (corners,) = grid.corners()
    assert sorted(map(tuple, corners.round(9).tolist())) == [(9.0, 5.0), (9.0, 6.0), (10.0, 5.0), (10.0, 6.0)]


def write_map(folder: Path, pixels: np.ndarray, **keys: object) -> Path:
    from PIL import Image

    Image.fromarray(pixels.astype(np.uint8)).save(folder / "map.png")
    lines = {"image": "map.png", "resolution": 0.5, "origin": [1.0, 2.0, 0.0], **keys}
    text = "".join(f"{key}: {value}\n" for key, value in lines.items())
    (folder / "map.yaml").write_text(text)
    return folder / "map.yaml"


def test_ros_thresholds_negate_and_unknown_cells(tmp_path: Path) -> None:
    # Occupancy p = (255 - value) / 255: 0 is occupied, 254 free, 200 (p = 0.22) unknown.
    pixels = np.array([[0, 254, 200], [254, 254, 254]])
    grid = OccupancyMap.load(write_map(tmp_path, pixels))
    assert grid.occupied.tolist() == [[True, False, True], [False, False, False]]
    assert grid.extent() == (1.0, 2.5, 2.0, 3.0) and grid.resolution == 0.5
    negated = OccupancyMap.load(write_map(tmp_path, pixels, negate=1))
    assert negated.occupied.tolist() == [[False, True, True], [True, True, True]]
    lenient = OccupancyMap.load(write_map(tmp_path, pixels, free_thresh=0.3))
    assert lenient.occupied.tolist() == [[True, False, False], [False, False, False]]


def test_a_saved_map_reads_back(tmp_path: Path) -> None:
    cells = np.random.default_rng(3).uniform(size=(7, 11)) < 0.3
    grid = OccupancyMap(cells, 0.25, (-1.0, 2.0, 0.1))
    save_map(grid, tmp_path / "hall.yaml")
    again = OccupancyMap.load(tmp_path / "hall.yaml")
    assert again == grid and again.source == str((tmp_path / "hall.yaml").resolve())


@pytest.mark.parametrize(
    ("text", "field", "message"),
    [
        ("resolution: 0.5\norigin: [0, 0, 0]\n", "image", "is required"),
        ("image: map.png\nresolution: 0.5\norigin: [0, 0]\n", "origin", r"must be \[x, y, yaw\]"),
        ("image: map.png\nresolution: -1\norigin: [0, 0, 0]\n", "resolution", "must be > 0"),
        ("image: nothere.png\nresolution: 0.5\norigin: [0, 0, 0]\n", "image", "cannot read 'nothere.png'"),
        ("image: map.png\nresolution: 0.5\norigin: [0, 0, 0]\nmode: fancy\n", "mode", "must be one of"),
        ("image: map.png\nresolution: 0.5\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", "free_thresh", "must not exceed occupied_thresh"),
        ("image: map.png\nresolution: 0.5\norigin: [0, 0, 0]\ncolour: red\n", "colour", "unknown key"),
        ("image: [map.png\n", "", "is not valid YAML"),
    ],
)
def test_a_bad_map_file_names_the_key(tmp_path: Path, text: str, field: str, message: str) -> None:
    write_map(tmp_path, np.zeros((2, 2)))
    (tmp_path / "map.yaml").write_text(text)
    with pytest.raises(ScenarioError, match=message) as info:
        OccupancyMap.load(tmp_path / "map.yaml")
    assert info.value.path == field and info.value.file == str(tmp_path / "map.yaml")


def test_a_map_or_image_that_is_not_a_regular_file_is_refused_without_reading(tmp_path: Path) -> None:
    import os

    os.mkfifo(tmp_path / "fifo.yaml")  # reading it would wait for a writer forever
    with pytest.raises(ScenarioError, match="is not a regular file"):
        OccupancyMap.load(tmp_path / "fifo.yaml")
    os.mkfifo(tmp_path / "fifo.pgm")
    (tmp_path / "map.yaml").write_text("image: fifo.pgm\nresolution: 0.5\norigin: [0, 0, 0]\n")
    with pytest.raises(ScenarioError, match=r"'fifo\.pgm' is not a regular file"):
        OccupancyMap.load(tmp_path / "map.yaml")


def test_an_image_that_is_not_one_is_refused(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"not an image")
    (tmp_path / "map.yaml").write_text("image: map.pgm\nresolution: 0.5\norigin: [0, 0, 0]\n")
    with pytest.raises(ScenarioError, match="not an image Pillow can read"):
        OccupancyMap.load(tmp_path / "map.yaml")


def test_the_pieces_are_the_polygons_then_the_maps_boxes() -> None:
    cells = np.zeros((4, 4), dtype=bool)
    cells[0, :] = True
    geometry = StaticGeometry((Polygon.box(0, 0, 1, 1), Polygon([[5, 5], [6, 5], [5.5, 6]])), (OccupancyMap(cells, 1.0),))
    assert len(geometry.pieces()) == 3 and bool(geometry) and not StaticGeometry()
    vertices, normals = geometry.padded()
    assert vertices.shape == normals.shape == (3, 4, 2)
    # The padded triangle measures as the triangle.
    distance = geometry.distance(np.array([5.5, 2.0]), np.array([4.0, 4.0]))
    assert distance[:, 1] == pytest.approx(Polygon([[5, 5], [6, 5], [5.5, 6]]).distance([[5.5, 4.0], [2.0, 4.0]]))
    with pytest.raises(ScenarioError, match=r"static.polygons\[0\]"):
        StaticGeometry(("not a polygon",))  # type: ignore[arg-type]


@settings(max_examples=80, deadline=None)
@given(
    st.lists(convex_polygons(), min_size=1, max_size=12),
    st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=1, max_size=5),
    st.floats(0.0, 20.0),
    st.integers(0, 2**32 - 1),
)
def test_the_least_distance_is_the_least_over_every_piece(
    shapes: list[np.ndarray], centres: list[tuple[float, float]], spread: float, seed: int
) -> None:
    # Pieces scattered over a 60 m square, points in clusters of any spread: the screened least
    # must be the least of every piece's distance, to the last bit.
    rng = np.random.default_rng(seed)
    geometry = StaticGeometry(tuple(Polygon(vertices + rng.uniform(-25, 25, size=2)) for vertices in shapes))
    points = np.array(centres)[:, None, :] + rng.uniform(-spread, spread, size=(len(centres), 7, 2))
    least = geometry.least_distance(points[..., 0], points[..., 1])
    every = geometry.distance(points[..., 0], points[..., 1])
    assert least.shape == points.shape[:2]
    np.testing.assert_array_equal(least, every.min(axis=-1))


def test_a_piece_the_cores_least_gaps_measure_is_measured_at_every_disc() -> None:
    # A long thin piece: the first disc passes its bounding circle within the limit but stays 5.1 m
    # from it, the second stays 1.5 m from its end, outside the circle's limit. A gap measured at
    # the first disc alone would be 5.1, neither the least nor infinite.
    geometry = StaticGeometry((Polygon(np.array([[-5.0, -0.1], [5.0, -0.1], [5.0, 0.1], [-5.0, 0.1]])),))
    x, y, required = np.array([[0.0], [6.5]]), np.array([[5.2], [0.0]]), np.zeros((2, 1))
    assert geometry.core_pieces().least_gaps(x, y, required, 0.5).tolist() == [1.5]
    assert geometry.core_pieces().least_gaps(x, y, required, 0.05).tolist() == [math.inf]


@given(
    st.lists(convex_polygons(), min_size=1, max_size=8),
    st.integers(1, 3),
    st.integers(1, 12),
    st.sampled_from([math.inf, 0.0, 1.0, 5.0]),
    st.integers(0, 2**32 - 1),
)
def test_the_cores_least_gaps_are_the_least_over_every_disc_node_and_piece(
    shapes: list[np.ndarray], discs: int, nodes: int, limit: float, seed: int
) -> None:
    """Stage 2's measure of the pieces (rust/src/geometry.rs) against numpy's signed distances:
    every gap below the limit is the least of every disc centre's distance less its requirement;
    a piece may be left unmeasured (infinite) only where that least is not below the limit."""
    rng = np.random.default_rng(seed)
    geometry = StaticGeometry(tuple(Polygon(vertices + rng.uniform(-15, 15, size=2)) for vertices in shapes))
    x, y = rng.uniform(-25, 25, size=(discs, nodes)), rng.uniform(-25, 25, size=(discs, nodes))
    required = rng.uniform(0.0, 3.0, size=(discs, nodes))
    gaps = geometry.core_pieces().least_gaps(x, y, required, limit)
    every = (geometry.distance(x, y) - required[..., None]).min(axis=(0, 1))
    assert gaps.shape == (len(geometry),)
    below = every < limit
    np.testing.assert_allclose(gaps[below], every[below], rtol=0, atol=1e-12)
    assert ((gaps[~below] == np.inf) | np.isclose(gaps[~below], every[~below], rtol=0, atol=1e-12)).all()


def test_the_cores_pieces_refuse_what_is_not_a_set_of_convex_polygons() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert len(StaticPieces(square, [4])) == 1
    with pytest.raises(InvalidInputError, match="vertices"):
        StaticPieces(square, [3])
    with pytest.raises(InvalidInputError, match="convex"):
        StaticPieces(np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.2], [1.0, 1.0]]), [4])
    pieces = StaticPieces(square, [4])
    with pytest.raises(InvalidInputError, match="shape"):
        pieces.least_gaps(np.zeros((1, 3)), np.zeros((1, 2)), np.zeros((1, 3)), 1.0)
