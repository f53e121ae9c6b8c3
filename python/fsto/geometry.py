"""Static geometry: convex polygons (walls, shelves, pillars) and occupancy-grid maps.

Every planner stage sees static geometry as convex polygons: a map's occupied cells become boxes,
cells of a row merged into runs and equal runs of consecutive rows into one box
(:meth:`OccupancyMap.boxes`). A map is read in ROS ``map_server``'s convention
(:meth:`OccupancyMap.load`): a YAML file naming a PGM or PNG image, its resolution and origin,
and the thresholds that make a pixel occupied, free or unknown; unknown cells count as occupied,
since nothing says they are free.

>>> from fsto import Polygon
>>> shelf = Polygon([[0, 0], [4, 0], [4, 1], [0, 1]])
>>> shelf.distance([[6.0, 0.5], [2.0, 0.5], [7.0, 5.0]]).round(3).tolist()
[2.0, -0.5, 5.0]
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from fsto import _core
from fsto.errors import shown
from fsto.model import FloatArray, ScenarioError, _array, _finite, _positive, arrays_equal

# A polygon of more vertices is better given as several pieces; Stage 2's rows scan every edge.
MAX_POLYGON_VERTICES = 64
# The most pixels a map image may have (a 4,000 x 4,000 image): beyond, reading and merging it
# outgrow a real-time service's memory and start-up.
MAX_MAP_PIXELS = 16_000_000
# The most convex pieces a scene may hold: a map's boxes count one each.
MAX_POLYGONS = 100_000

# Relative tolerance of the convexity test: collinear neighbours within it count as straight.
CONVEX_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Polygon:
    """A convex polygon, its vertices in order (either way round; kept counter-clockwise). A
    non-convex outline is given as several convex pieces: one is refused, naming the vertex
    where it turns the wrong way."""

    vertices: FloatArray

    def __post_init__(self) -> None:
        vertices = _array("vertices", self.vertices, (2,))
        if not 3 <= len(vertices) <= MAX_POLYGON_VERTICES:
            raise ScenarioError("vertices", f"needs from 3 to {MAX_POLYGON_VERTICES} vertices, got {len(vertices)}")
        edges = np.roll(vertices, -1, axis=0) - vertices
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        scale = float(lengths.max())
        if (lengths <= CONVEX_TOLERANCE * scale).any() or scale == 0.0:
            bad = int(np.argmax(lengths <= CONVEX_TOLERANCE * scale))
            raise ScenarioError("vertices", f"vertex {(bad + 1) % len(vertices)} repeats vertex {bad}")
        area = 0.5 * float(np.sum(vertices[:, 0] * np.roll(vertices[:, 1], -1) - np.roll(vertices[:, 0], -1) * vertices[:, 1]))
        if abs(area) <= CONVEX_TOLERANCE * scale * scale:
            raise ScenarioError("vertices", "enclose no area (the vertices are collinear)")
        if area < 0:
            vertices = vertices[::-1].copy()
            edges = np.roll(vertices, -1, axis=0) - vertices
        turns = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
        if (turns < -CONVEX_TOLERANCE * scale * scale).any():
            bad = (int(np.argmax(turns < -CONVEX_TOLERANCE * scale * scale)) + 1) % len(vertices)
            raise ScenarioError(
                "vertices", f"are not convex: the outline turns the other way at vertex {bad}; give it as several convex pieces"
            )
        # All turns one way but winding more than once round: a star, not a convex polygon.
        headings = np.arctan2(edges[:, 1], edges[:, 0])
        winding = float(np.sum(np.mod(np.roll(headings, -1) - headings, 2 * math.pi)))
        if winding > 2 * math.pi * (1 + 1e-6):
            raise ScenarioError("vertices", "wind round more than once: a convex polygon's outline does not cross itself")
        vertices.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)

    def __eq__(self, other: object) -> bool:
        return arrays_equal(self, other, ("vertices",))

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def box(cls, x_min: float, y_min: float, x_max: float, y_max: float) -> Polygon:
        """The axis-aligned rectangle between two corners."""
        return cls(np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]], dtype=np.float64))

    @cached_property
    def normals(self) -> FloatArray:
        """The outward unit normal of each edge ``vertices[i] -> vertices[i + 1]``."""
        edges = np.roll(self.vertices, -1, axis=0) - self.vertices
        normals: FloatArray = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.hypot(edges[:, 0], edges[:, 1])[:, None]
        return normals

    def distance(self, points: npt.ArrayLike) -> FloatArray:
        """Signed distance of each point (n, 2) from the polygon: the distance to it outside, less
        than 0 inside (minus the distance to the boundary)."""
        points = np.asarray(points, dtype=np.float64)
        return polygon_distance(points[..., 0], points[..., 1], self.vertices, self.normals)


def polygon_distance(x: FloatArray, y: FloatArray, vertices: FloatArray, normals: FloatArray) -> FloatArray:
    """Signed distances of the points ``x``, ``y`` from convex polygons of ``vertices`` and edge
    ``normals`` (..., m, 2), the points' shape and the polygons' leading shape broadcast against
    each other (:func:`frame_distance` of their :func:`edge_frames`)."""
    return frame_distance(x, y, edge_frames(vertices, normals))


def edge_frames(vertices: FloatArray, normals: FloatArray) -> FloatArray:
    """What :func:`frame_distance` measures convex polygons of ``vertices`` and edge ``normals``
    (..., m, 2) by, channel first, (7, ..., m): each edge's start vertex (x, y), its vector (x, y),
    the inverse of its squared length (0 for an edge of no length, as padding makes) and its
    outward normal (x, y)."""
    ax, ay = vertices[..., 0], vertices[..., 1]
    ex, ey = np.roll(ax, -1, axis=-1) - ax, np.roll(ay, -1, axis=-1) - ay
    length = ex * ex + ey * ey
    inverse = np.divide(1.0, length, out=np.zeros_like(length), where=length > 0.0)
    frames: FloatArray = np.stack([ax, ay, ex, ey, inverse, normals[..., 0], normals[..., 1]])
    return frames


def frame_distance(x: FloatArray, y: FloatArray, frames: FloatArray) -> FloatArray:
    """Signed distances of the points ``x``, ``y`` from convex polygons given by their
    :func:`edge_frames` (7, ..., m), the points' shape and the polygons' leading shape broadcast
    against each other. Outside, the distance to the nearest edge; inside, the largest of the
    edges' signed line distances, which for a convex polygon is minus the distance to its
    boundary."""
    px, py = np.asarray(x)[..., None], np.asarray(y)[..., None]
    rx, ry = px - frames[0], py - frames[1]
    ex, ey = frames[2], frames[3]
    share = np.minimum(np.maximum((rx * ex + ry * ey) * frames[4], 0.0), 1.0)
    dx, dy = rx - share * ex, ry - share * ey
    outside = np.sqrt(np.min(dx * dx + dy * dy, axis=-1))
    lines = np.max(rx * frames[5] + ry * frames[6], axis=-1)
    distance: FloatArray = np.where(lines > 0.0, outside, lines)
    return distance


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An occupancy grid: ``occupied`` (rows, columns) with row 0 at the top of the image, as map
    images are drawn, cells ``resolution`` metres wide, and ``origin`` (x, y, yaw) the pose of the
    image's lower-left corner, as in ROS ``map_server``. ``source`` is the YAML file it was read
    from, if any: a saved scenario refers to it instead of copying the cells.

    >>> import numpy as np
    >>> from fsto import OccupancyMap
    >>> cells = np.zeros((4, 6), dtype=bool)
    >>> cells[1:3, 2:5] = True
    >>> OccupancyMap(cells, resolution=0.5).boxes().tolist()
    [[1.0, 0.5, 2.5, 1.5]]
    """

    occupied: npt.NDArray[np.bool_]
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        cells = np.asarray(self.occupied)
        if cells.dtype != np.bool_ or cells.ndim != 2 or min(cells.shape) < 1:
            raise ScenarioError("occupied", f"must be a 2-D boolean array of at least one cell, got {shown(self.occupied)}")
        if cells.size > MAX_MAP_PIXELS:
            raise ScenarioError("occupied", f"has {cells.size} cells, more than {MAX_MAP_PIXELS:,}: use a coarser map")
        cells = cells.copy()
        cells.setflags(write=False)
        object.__setattr__(self, "occupied", cells)
        object.__setattr__(self, "resolution", _positive("resolution", self.resolution))
        if not isinstance(self.origin, (tuple, list)) or len(self.origin) != 3:
            raise ScenarioError("origin", f"must be [x, y, yaw], got {shown(self.origin)}")
        object.__setattr__(self, "origin", tuple(_finite(f"origin[{i}]", v) for i, v in enumerate(self.origin)))

    def __eq__(self, other: object) -> bool:
        return arrays_equal(self, other, ("occupied", "resolution", "origin"))

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> OccupancyMap:
        """Reads a ROS ``map_server`` map: the YAML file's ``image`` (relative to the YAML file),
        ``resolution``, ``origin``, ``occupied_thresh``, ``free_thresh``, ``negate`` and ``mode``
        ("trinary", the default, or "scale": a pixel's occupancy ``p`` is ``(255 - value) / 255``,
        or ``value / 255`` with ``negate``; "raw": ``value / 100``). A cell is occupied where
        ``p > occupied_thresh`` and unknown unless ``p < free_thresh``; unknown counts as occupied."""
        from fsto.map_file import load_map

        return load_map(path)

    @cached_property
    def _boxes(self) -> FloatArray:
        rows, columns = self.occupied.shape
        # Runs of occupied cells per row: where a row's cells change, padded with free cells.
        padded = np.zeros((rows, columns + 2), dtype=np.int8)
        padded[:, 1:-1] = self.occupied
        change = np.diff(padded, axis=1)
        row, begin = np.nonzero(change == 1)
        _, end = np.nonzero(change == -1)
        # Runs with the same ends in consecutive rows make one box: sorted by ends, then row, a
        # run starts a box unless the one before it has its ends and lies in the row above.
        order = np.lexsort((row, end, begin))
        row, begin, end = row[order], begin[order], end[order]
        continues = np.zeros(len(row), dtype=bool)
        continues[1:] = (begin[1:] == begin[:-1]) & (end[1:] == end[:-1]) & (row[1:] == row[:-1] + 1)
        first = np.flatnonzero(~continues)
        last = np.append(first[1:], len(row))[: len(first)] - 1
        res = self.resolution
        # Cells to metres in the map's frame: column c spans [c, c + 1) res, row r (from the top)
        # spans y from (rows - r - 1) res to (rows - r) res.
        out = np.column_stack([begin[first] * res, (rows - row[last] - 1) * res, end[first] * res, (rows - row[first]) * res])
        out = out.astype(np.float64)
        out.setflags(write=False)
        return out

    def boxes(self) -> FloatArray:
        """The occupied cells merged into boxes ``[x_min, y_min, x_max, y_max]`` (n, 4) in the
        map's own frame (before the origin's shift and yaw)."""
        return self._boxes

    def corners(self) -> FloatArray:
        """The boxes' corners (boxes, 4, 2) counter-clockwise in the world frame: turned by the
        origin's yaw, then shifted."""
        x0, y0, yaw = self.origin
        cos, sin = math.cos(yaw), math.sin(yaw)
        boxes = self.boxes()
        corners = np.stack([boxes[:, [0, 1]], boxes[:, [2, 1]], boxes[:, [2, 3]], boxes[:, [0, 3]]], axis=1)
        world = np.empty_like(corners)
        world[..., 0] = x0 + cos * corners[..., 0] - sin * corners[..., 1]
        world[..., 1] = y0 + sin * corners[..., 0] + cos * corners[..., 1]
        return world

    def extent(self) -> tuple[float, float, float, float]:
        """``x_min, x_max, y_min, y_max`` of the image in the world frame (yaw 0)."""
        rows, columns = self.occupied.shape
        x0, y0, _ = self.origin
        return x0, x0 + columns * self.resolution, y0, y0 + rows * self.resolution


@dataclass(frozen=True, eq=False)
class StaticGeometry:
    """What never moves: convex ``polygons`` and occupancy-grid ``maps``. The planner sees the
    union of the convex pieces, the polygons and the maps' boxes, as arrays (:meth:`padded`), and
    rasterizes it for Stage 1 once per grid (``fsto.rough``), so that a service planning many
    times in one scene pays for it once."""

    polygons: tuple[Polygon, ...] = ()
    maps: tuple[OccupancyMap, ...] = ()
    # Stage 1's rasters of the pieces, per grid and ego (fsto.rough); not part of the value.
    _rasters: dict[Any, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, kind in (("polygons", Polygon), ("maps", OccupancyMap)):
            try:
                items = tuple(getattr(self, name))
            except TypeError:
                raise ScenarioError(
                    f"static.{name}", f"must be a sequence of fsto.{kind.__name__}, got {shown(getattr(self, name))}"
                ) from None
            for index, item in enumerate(items):
                if not isinstance(item, kind):
                    raise ScenarioError(f"static.{name}[{index}]", f"must be an fsto.{kind.__name__}, got {shown(item)}")
            object.__setattr__(self, name, items)
        if len(self) > MAX_POLYGONS:
            raise ScenarioError("static", f"holds {len(self)} convex pieces, more than {MAX_POLYGONS:,}: use coarser maps")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, StaticGeometry) and self.polygons == other.polygons and self.maps == other.maps

    __hash__ = None  # type: ignore[assignment]

    def __bool__(self) -> bool:
        return len(self) > 0

    @cached_property
    def _arrays(self) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp]]:
        boxes = [grid.corners() for grid in self.maps]
        most = max([len(p.vertices) for p in self.polygons] + [4] * bool(boxes), default=3)
        count = len(self.polygons) + sum(len(b) for b in boxes)
        vertices = np.empty((count, most, 2))
        counts = np.empty(count, dtype=np.intp)
        for index, piece in enumerate(self.polygons):
            m = len(piece.vertices)
            # Repeating the last vertex adds edges of no length through it.
            vertices[index, :m], vertices[index, m:], counts[index] = piece.vertices, piece.vertices[-1], m
        first = len(self.polygons)
        for corners in boxes:
            vertices[first : first + len(corners), :4] = corners
            vertices[first : first + len(corners), 4:] = corners[:, 3:4]
            counts[first : first + len(corners)] = 4
            first += len(corners)
        # Each edge's outward normal; an edge of no length takes the closing edge's, whose line
        # passes through the repeated vertex too.
        edges = np.roll(vertices, -1, axis=1) - vertices
        lengths = np.hypot(edges[..., 0], edges[..., 1])
        closing = edges[np.arange(count), -1]
        closing = closing / np.hypot(closing[:, 0], closing[:, 1])[:, None]
        normals = np.where(
            lengths[..., None] > 0, np.stack([edges[..., 1], -edges[..., 0]], axis=-1) / np.maximum(lengths, 1e-300)[..., None], 0.0
        )
        normals = np.where(lengths[..., None] > 0, normals, np.stack([closing[:, 1], -closing[:, 0]], axis=-1)[:, None, :])
        for array in (vertices, normals, counts):
            array.setflags(write=False)
        return vertices, normals, counts

    def __len__(self) -> int:
        """How many convex pieces: the polygons and every map's boxes."""
        return len(self._arrays[2])

    def padded(self) -> tuple[FloatArray, FloatArray]:
        """Every piece's vertices and edge normals (pieces, m, 2): the polygons, then each map's
        boxes, padded to one vertex count m by repeating each piece's last vertex, which is what
        :func:`polygon_distance` takes."""
        vertices, normals, _ = self._arrays
        return vertices, normals

    @cached_property
    def _frames(self) -> FloatArray:
        vertices, normals, _ = self._arrays
        frames = edge_frames(vertices, normals)
        frames.setflags(write=False)
        return frames

    def edge_frames(self) -> FloatArray:
        """Every piece's :func:`edge_frames` (7, pieces, m), computed once: what the verifier
        measures the pieces by (:func:`frame_distance`)."""
        return self._frames

    def vertices_of(self, index: int) -> FloatArray:
        """The vertices of piece ``index``, counter-clockwise."""
        vertices, _, counts = self._arrays
        return vertices[index, : counts[index]]

    @cached_property
    def _circles(self) -> FloatArray:
        vertices, _, _ = self._arrays
        centre = (vertices.min(axis=1) + vertices.max(axis=1)) / 2.0
        radius = np.hypot(*(vertices - centre[:, None]).transpose(2, 0, 1)).max(axis=1)
        circles = np.column_stack([centre, radius])
        circles.setflags(write=False)
        return circles

    @cached_property
    def _core_pieces(self) -> _core.StaticPieces:
        vertices, counts = self.flat_vertices()
        return _core.StaticPieces(vertices, counts)

    def core_pieces(self) -> _core.StaticPieces:
        """Every piece as the core measures it for Stage 2 (:func:`fsto.ocp.piece_gaps`), built once."""
        return self._core_pieces

    def circles(self) -> FloatArray:
        """A circle holding each piece, (pieces, 3): the centre of its vertices' box and the
        farthest vertex."""
        return self._circles

    def pieces(self) -> tuple[Polygon, ...]:
        """Every piece as a :class:`Polygon`: the polygons, then each map's boxes."""
        return self.polygons + tuple(Polygon(self.vertices_of(i)) for i in range(len(self.polygons), len(self)))

    def flat_vertices(self, kept: npt.NDArray[np.bool_] | None = None) -> tuple[FloatArray, list[int]]:
        """The vertices of every piece (or of the ``kept`` ones), one piece after another (n, 2),
        and each piece's count: what ``fsto._core`` takes."""
        vertices, _, counts = self._arrays
        chosen = np.arange(len(counts)) if kept is None else np.flatnonzero(kept)
        real = np.arange(vertices.shape[1])[None, :] < counts[chosen][:, None]
        return vertices[chosen][real], counts[chosen].tolist()

    def distance(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Signed distance of each point from each piece, shape ``x.shape + (pieces,)``."""
        return frame_distance(np.asarray(x, dtype=np.float64)[..., None], np.asarray(y, dtype=np.float64)[..., None], self._frames)

    def least_distance(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Signed distance of each point from the nearest piece, shape ``x.shape``: the least of
        :meth:`distance`, from the pieces that can hold it only. With the points within ``spread``
        of their box's centre ``c``, every point is within ``d(c) + spread`` of the piece nearest to
        ``c`` (a signed distance moves no faster than the point), and no nearer than its distance
        from ``c``'s bounding circle, less ``spread``, to any other: the pieces whose circle bound
        exceeds the first figure cannot be the nearest."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        centre = np.array([(x.min() + x.max()) / 2.0, (y.min() + y.max()) / 2.0])
        spread = float(np.hypot(x - centre[0], y - centre[1]).max())
        circles = self.circles()
        frames = self._frames
        farthest = float(frame_distance(centre[0], centre[1], frames).min()) + spread
        near = np.hypot(circles[:, 0] - centre[0], circles[:, 1] - centre[1]) - circles[:, 2] - spread <= farthest
        least: FloatArray = frame_distance(x[..., None], y[..., None], frames[:, near]).min(axis=-1)
        return least
