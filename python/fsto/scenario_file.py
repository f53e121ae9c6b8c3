"""The scenario file format ``fsto.scenario/2`` (JSON; schema in ``scenario.schema.json``), which
also reads ``fsto.scenario/1`` files: /2 adds the optional ``static`` geometry.

Vehicle fields are optional overrides of Table I; goal and start fields other than x and y
default to 0. An obstacle has a ``radius`` and exactly one trajectory key: ``bezier`` (control
points, with an optional ``duration`` that defaults to the horizon), ``waypoints`` or ``samples``
(``{"t", "x", "y"}``), or ``position`` with an optional ``velocity``. ``static`` holds
``polygons`` (each a list of [x, y] vertices of a convex polygon) and ``maps``: each either
``{"yaml": path}``, a ROS ``map_server`` YAML file (relative to the scenario file), or inline
``{"resolution", "origin", "rows"}`` with one string per image row from the top, ``#`` for an
occupied cell and ``.`` for a free one.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
from collections.abc import Callable
from dataclasses import fields
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from fsto.errors import LARGEST, SMALLEST, is_number, shown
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
    Trajectory,
    Vehicle,
    Waypoints,
)

if TYPE_CHECKING:
    from fsto.fleet import Fleet

FORMAT = "fsto.scenario/2"
FORMATS = (FORMAT, "fsto.scenario/1")
FLEET_FORMAT = "fsto.fleet/1"
T = TypeVar("T")


def _object(value: Any, path: str, required: set[str], optional: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(path, f"must be an object, got {type(value).__name__}")
    unknown = sorted(set(value) - required - optional)
    if unknown:
        raise ScenarioError(f"{path}.{unknown[0]}" if path else unknown[0], f"unknown key; expected one of {sorted(required | optional)}")
    missing = sorted(required - set(value))
    if missing:
        raise ScenarioError(f"{path}.{missing[0]}" if path else missing[0], "is required")
    return value


def _build(path: str, make: Callable[[], T]) -> T:
    """Runs a constructor and puts the document path in front of its error's path."""
    try:
        return make()
    except ScenarioError as err:
        inner = err.path
        full = inner if not path or inner.startswith(f"{path}.") else f"{path}.{inner}" if inner else path
        raise ScenarioError(full, err.message) from None
    except TypeError as err:
        raise ScenarioError(path, f"has a value of the wrong type ({err})") from None


def _state(value: Any, path: str) -> State:
    names = {f.name for f in fields(State)}
    data = _object(value, path, {"x", "y"}, names - {"x", "y"})
    return _build(path, lambda: State(**data))


def _trajectory(data: dict[str, Any], path: str, horizon: float) -> Trajectory:
    kinds = [key for key in ("bezier", "waypoints", "samples", "position") if key in data]
    if len(kinds) != 1:
        raise ScenarioError(path, f"needs exactly one of bezier, waypoints, samples, position; got {kinds}")
    kind = kinds[0]
    companions = {"bezier": {"duration"}, "position": {"velocity"}}.get(kind, set())
    stray = sorted(set(data) - {"radius", kind} - companions)
    if stray:
        raise ScenarioError(f"{path}.{stray[0]}", f"does not go with {kind}: {kind} takes {sorted(companions) or 'nothing more'}")
    if kind == "bezier":
        return _build(path, lambda: Bezier(data["bezier"], data.get("duration", horizon)))
    if kind == "position":
        return _build(path, lambda: ConstantVelocity(tuple(data["position"]), tuple(data.get("velocity", (0.0, 0.0)))))
    timed = _object(data[kind], f"{path}.{kind}", {"t", "x", "y"}, set())
    cls = Waypoints if kind == "waypoints" else Samples
    return _build(path, lambda: cls(timed["t"], timed["x"], timed["y"]))


def _static(value: Any, base: str) -> StaticGeometry:
    data = _object(value, "static", set(), {"polygons", "maps"})
    polygons, maps = data.get("polygons", []), data.get("maps", [])
    for name, items in (("polygons", polygons), ("maps", maps)):
        if not isinstance(items, list):
            raise ScenarioError(f"static.{name}", f"must be a list, got {type(items).__name__}")
    pieces = tuple(_build(f"static.polygons[{i}]", functools.partial(Polygon, vertices)) for i, vertices in enumerate(polygons))
    grids = tuple(_map(raw, f"static.maps[{i}]", base) for i, raw in enumerate(maps))
    return _build("static", lambda: StaticGeometry(pieces, grids))


def _map(raw: Any, path: str, base: str) -> OccupancyMap:
    if isinstance(raw, dict) and "yaml" in raw:
        entry = _object(raw, path, {"yaml"}, set())
        if not isinstance(entry["yaml"], str) or not entry["yaml"]:
            raise ScenarioError(f"{path}.yaml", f"must be a file name, got {shown(entry['yaml'])}")
        try:
            return OccupancyMap.load(os.path.join(base, entry["yaml"]))
        except ScenarioError as err:
            inside = f"{err.path}: " if err.path else ""
            raise ScenarioError(f"{path}.yaml", f"{err.file}: {inside}{err.message}" if err.file else err.message) from None
    entry = _object(raw, path, {"resolution", "rows"}, {"origin"})
    rows = entry["rows"]
    if not isinstance(rows, list) or not rows or not all(isinstance(row, str) for row in rows):
        raise ScenarioError(f"{path}.rows", "must be a non-empty list of strings of '#' (occupied) and '.' (free)")
    widths = {len(row) for row in rows}
    if len(widths) != 1 or 0 in widths:
        raise ScenarioError(f"{path}.rows", f"must all have one length, got lengths {sorted(widths)[:4]}")
    for index, row in enumerate(rows):
        if set(row) - {"#", "."}:
            raise ScenarioError(f"{path}.rows[{index}]", f"may hold '#' and '.' only, got {shown(sorted(set(row) - {'#', '.'})[0])}")
    cells = np.array([[c == "#" for c in row] for row in rows], dtype=bool)
    origin = entry.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list) or len(origin) != 3:
        raise ScenarioError(f"{path}.origin", f"must be [x, y, yaw], got {shown(origin)}")
    return _build(path, lambda: OccupancyMap(cells, entry["resolution"], tuple(origin)))


def from_dict(document: Any, base: str = ".") -> Scenario:
    """The scenario a document describes; map files are looked up relative to ``base``."""
    data = _object(document, "", {"format", "horizon", "map", "start", "goal"}, {"vehicle", "obstacles", "static"})
    if data["format"] not in FORMATS:
        raise ScenarioError("format", f"must be one of {FORMATS}, got {shown(data['format'])}")
    if "static" in data and data["format"] != FORMAT:
        raise ScenarioError("static", f"needs format {FORMAT!r}: {data['format']} files have no static geometry")
    bounds, horizon, obstacles, static = _scene(data, base)
    vehicle = _vehicle(data.get("vehicle", {}), "vehicle")
    start, goal = _state(data["start"], "start"), _state(data["goal"], "goal")
    return _build("", lambda: Scenario(bounds, horizon, start, goal, obstacles, vehicle, static))


def _vehicle(value: Any, path: str) -> Vehicle:
    data = _object(value, path, set(), {f.name for f in fields(Vehicle)})
    return _build(path, lambda: Vehicle(**data))


def _scene(data: dict[str, Any], base: str) -> tuple[MapBounds, float, tuple[Obstacle, ...], StaticGeometry]:
    """What a scenario and a fleet share: the map, the horizon, the obstacles, the static geometry."""
    horizon = _build("horizon", lambda: _positive_horizon(data["horizon"]))
    map_data = _object(data["map"], "map", {"x_min", "x_max", "y_min", "y_max"}, set())
    bounds = _build("map", lambda: MapBounds(**map_data))
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles", f"must be a list, got {type(raw_obstacles).__name__}")
    obstacles = []
    for index, raw in enumerate(raw_obstacles):
        path = f"obstacles[{index}]"
        entry = _object(raw, path, {"radius"}, {"bezier", "duration", "waypoints", "samples", "position", "velocity"})
        trajectory = _trajectory(entry, path, horizon)
        obstacles.append(_build(path, functools.partial(Obstacle, entry["radius"], trajectory)))
    static = _static(data["static"], base) if "static" in data else StaticGeometry()
    return bounds, horizon, tuple(obstacles), static


def fleet_from_dict(document: Any, base: str = ".") -> Fleet:
    """The fleet an ``fsto.fleet/1`` document describes; map files relative to ``base``."""
    from fsto.fleet import Fleet, FleetVehicle

    data = _object(document, "", {"format", "horizon", "map", "vehicles"}, {"obstacles", "static"})
    if data["format"] != FLEET_FORMAT:
        raise ScenarioError("format", f"must be {FLEET_FORMAT!r}, got {shown(data['format'])}")
    bounds, horizon, obstacles, static = _scene(data, base)
    raw_vehicles = data["vehicles"]
    if not isinstance(raw_vehicles, list):
        raise ScenarioError("vehicles", f"must be a list, got {type(raw_vehicles).__name__}")
    members = []
    for index, raw in enumerate(raw_vehicles):
        path = f"vehicles[{index}]"
        entry = _object(raw, path, {"start", "goal"}, {"vehicle"})
        vehicle = _vehicle(entry.get("vehicle", {}), f"{path}.vehicle")
        members.append(FleetVehicle(_state(entry["start"], f"{path}.start"), _state(entry["goal"], f"{path}.goal"), vehicle))
    return _build("", lambda: Fleet(bounds, horizon, tuple(members), obstacles, static))


def _positive_horizon(value: Any) -> float:
    if not is_number(value) or value <= 0:
        raise ScenarioError("", f"must be a finite number > 0, got {shown(value)}")
    if not SMALLEST <= value <= LARGEST:
        raise ScenarioError("", f"must be from {SMALLEST:g} to {LARGEST:g} s (fsto's working range), got {shown(value)}")
    return float(value)


def _trajectory_dict(trajectory: Trajectory, horizon: float) -> dict[str, Any]:
    if isinstance(trajectory, Bezier):
        out: dict[str, Any] = {"bezier": trajectory.points.tolist()}
        if trajectory.duration != horizon:
            out["duration"] = trajectory.duration
        return out
    if isinstance(trajectory, Waypoints):
        return {trajectory.key: {"t": trajectory.t.tolist(), "x": trajectory.x.tolist(), "y": trajectory.y.tolist()}}
    if isinstance(trajectory, Shifted):
        raise ScenarioError("", "a shifted prediction (fsto.Shifted) has no file form; save the scenario it was taken from")
    out = {"position": list(trajectory.position)}
    if trajectory.velocity != (0.0, 0.0):
        out["velocity"] = list(trajectory.velocity)
    return out


def _values(obj: object) -> dict[str, float]:
    return {f.name: getattr(obj, f.name) for f in fields(obj)}  # type: ignore[arg-type]


def to_dict(scenario: Scenario, base: str | None = None) -> dict[str, Any]:
    """The document of ``scenario``; a map read from a file is referred to relative to ``base``
    (the folder the document goes to; absolute without one), any other map written inline."""
    document = {
        "format": FORMAT,
        "horizon": scenario.horizon,
        "map": _values(scenario.map),
        "vehicle": _values(scenario.vehicle),
        "start": _values(scenario.start),
        "goal": _values(scenario.goal),
    }
    return document | _scene_dict(scenario.horizon, scenario.obstacles, scenario.static, base)


def fleet_to_dict(fleet: Fleet, base: str | None = None) -> dict[str, Any]:
    """The ``fsto.fleet/1`` document of ``fleet`` (maps as in :func:`to_dict`)."""
    vehicles = [{"start": _values(m.start), "goal": _values(m.goal), "vehicle": _values(m.vehicle)} for m in fleet.vehicles]
    document = {"format": FLEET_FORMAT, "horizon": fleet.horizon, "map": _values(fleet.map), "vehicles": vehicles}
    return document | _scene_dict(fleet.horizon, fleet.obstacles, fleet.static, base)


def _scene_dict(horizon: float, obstacles: tuple[Obstacle, ...], static: StaticGeometry, base: str | None) -> dict[str, Any]:
    document: dict[str, Any] = {"obstacles": [{"radius": o.radius, **_trajectory_dict(o.trajectory, horizon)} for o in obstacles]}
    if static.polygons or static.maps:
        document["static"] = {
            "polygons": [piece.vertices.tolist() for piece in static.polygons],
            "maps": [_map_dict(grid, base) for grid in static.maps],
        }
    return document


def _map_dict(grid: OccupancyMap, base: str | None) -> dict[str, Any]:
    if grid.source is not None:
        reference = grid.source
        if base is not None:
            with contextlib.suppress(ValueError):  # another drive: keep the absolute path
                reference = os.path.relpath(grid.source, base)
        return {"yaml": reference}
    rows = ["".join("#" if cell else "." for cell in row) for row in grid.occupied]
    return {"resolution": grid.resolution, "origin": list(grid.origin), "rows": rows}


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object, refusing a key given twice (json would keep the last silently)."""
    keys = [key for key, _ in pairs]
    twice = sorted({key for key in keys if keys.count(key) > 1})
    if twice:
        raise ScenarioError(twice[0], "is given twice in one object")
    return dict(pairs)


def load(path: str | os.PathLike[str]) -> Scenario:
    """Reads an fsto.scenario/2 or /1 file; every problem is a :class:`ScenarioError` naming the file and
    the field."""
    return _read(path, from_dict, "scenario file")


def load_fleet(path: str | os.PathLike[str]) -> Fleet:
    """Reads an fsto.fleet/1 file, its errors as :func:`load`'s."""
    return _read(path, fleet_from_dict, "fleet file")


def _read(path: str | os.PathLike[str], parse: Callable[[Any, str], T], kind: str) -> T:
    name = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as file:
            document = json.load(file, object_pairs_hook=_unique_keys)
        return parse(document, os.path.dirname(os.path.abspath(name)))
    except OSError as err:
        raise ScenarioError("", f"cannot read {kind} {name!r}: {err.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise ScenarioError("", f"{name!r} is not valid JSON: {shown(str(err), 120)}") from None
    except ScenarioError as err:
        raise ScenarioError(err.path, err.message, file=name) from None
    except ValueError as err:  # an integer literal of more than 4,300 digits
        raise ScenarioError("", f"{name!r}: {shown(str(err), 120)}") from None


def save(scenario: Scenario, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
    """Writes ``scenario`` to ``path`` atomically (:mod:`fsto.output`); with ``overwrite`` off an
    existing file is an :class:`fsto.OutputError`."""
    _write(to_dict(scenario, _folder(path)), path, overwrite)


def save_fleet(fleet: Fleet, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
    """Writes ``fleet`` to ``path`` as :func:`save` writes a scenario."""
    _write(fleet_to_dict(fleet, _folder(path)), path, overwrite)


def _folder(path: str | os.PathLike[str]) -> str:
    return os.path.dirname(os.path.abspath(os.fspath(path)))


def _write(document: dict[str, Any], path: str | os.PathLike[str], overwrite: bool) -> None:
    from fsto import output

    output.write_text(path, json.dumps(document, indent=1) + "\n", overwrite=overwrite)
