"""The scenario file format ``fsto.scenario/1`` (JSON; schema in ``scenario.schema.json``).

Vehicle fields are optional overrides of Table I; goal and start fields other than x and y
default to 0. An obstacle has a ``radius`` and exactly one trajectory key: ``bezier`` (control
points, with an optional ``duration`` that defaults to the horizon), ``waypoints`` or ``samples``
(``{"t", "x", "y"}``), or ``position`` with an optional ``velocity``.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable
from dataclasses import fields
from typing import Any, TypeVar

from fsto.errors import LARGEST, SMALLEST, is_number, shown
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

FORMAT = "fsto.scenario/1"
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


def from_dict(document: Any) -> Scenario:
    data = _object(document, "", {"format", "horizon", "map", "start", "goal"}, {"vehicle", "obstacles"})
    if data["format"] != FORMAT:
        raise ScenarioError("format", f"must be {FORMAT!r}, got {shown(data['format'])}")
    horizon = _build("horizon", lambda: _positive_horizon(data["horizon"]))
    map_data = _object(data["map"], "map", {"x_min", "x_max", "y_min", "y_max"}, set())
    bounds = _build("map", lambda: MapBounds(**map_data))
    vehicle_data = _object(data.get("vehicle", {}), "vehicle", set(), {f.name for f in fields(Vehicle)})
    vehicle = _build("vehicle", lambda: Vehicle(**vehicle_data))
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles", f"must be a list, got {type(raw_obstacles).__name__}")
    obstacles = []
    for index, raw in enumerate(raw_obstacles):
        path = f"obstacles[{index}]"
        entry = _object(raw, path, {"radius"}, {"bezier", "duration", "waypoints", "samples", "position", "velocity"})
        trajectory = _trajectory(entry, path, horizon)
        obstacles.append(_build(path, functools.partial(Obstacle, entry["radius"], trajectory)))
    start, goal = _state(data["start"], "start"), _state(data["goal"], "goal")
    return _build("", lambda: Scenario(bounds, horizon, start, goal, tuple(obstacles), vehicle))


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


def to_dict(scenario: Scenario) -> dict[str, Any]:
    def values(obj: object) -> dict[str, float]:
        return {f.name: getattr(obj, f.name) for f in fields(obj)}  # type: ignore[arg-type]

    return {
        "format": FORMAT,
        "horizon": scenario.horizon,
        "map": values(scenario.map),
        "vehicle": values(scenario.vehicle),
        "start": values(scenario.start),
        "goal": values(scenario.goal),
        "obstacles": [{"radius": o.radius, **_trajectory_dict(o.trajectory, scenario.horizon)} for o in scenario.obstacles],
    }


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object, refusing a key given twice (json would keep the last silently)."""
    keys = [key for key, _ in pairs]
    twice = sorted({key for key in keys if keys.count(key) > 1})
    if twice:
        raise ScenarioError(twice[0], "is given twice in one object")
    return dict(pairs)


def load(path: str | os.PathLike[str]) -> Scenario:
    """Reads an fsto.scenario/1 file; every problem is a :class:`ScenarioError` naming the file and
    the field."""
    name = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as file:
            document = json.load(file, object_pairs_hook=_unique_keys)
        return from_dict(document)
    except OSError as err:
        raise ScenarioError("", f"cannot read scenario file {name!r}: {err.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise ScenarioError("", f"{name!r} is not valid JSON: {shown(str(err), 120)}") from None
    except ScenarioError as err:
        raise ScenarioError(err.path, err.message, file=name) from None
    except ValueError as err:  # an integer literal of more than 4,300 digits
        raise ScenarioError("", f"{name!r}: {shown(str(err), 120)}") from None


def save(scenario: Scenario, path: str | os.PathLike[str], *, overwrite: bool = True) -> None:
    """Writes ``scenario`` to ``path`` atomically (:mod:`fsto.output`); with ``overwrite`` off an
    existing file is an :class:`fsto.OutputError`."""
    from fsto import output

    output.write_text(path, json.dumps(to_dict(scenario), indent=1) + "\n", overwrite=overwrite)
