"""Hostile input: random and adversarial documents and scenarios. Every outcome is a valid result
with an honest status or one of fsto's own exceptions, never another exception, and a success
always passes the verifier.

The CI profile tries 200 inputs per test (40 plans, 20 terminal-safe plans, 10 closed-loop runs);
``pytest tests/test_fuzz.py --hypothesis-profile=fuzz -o faulthandler_timeout=0`` runs the long
campaign (100,000 per test, 20,000 plans).
"""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from brute_force import trajectory_clearance
from fsto import (
    Bezier,
    ConstantVelocity,
    FstoError,
    MapBounds,
    Obstacle,
    OccupancyMap,
    OcpSettings,
    Planner,
    PlannerSettings,
    PlanResult,
    PlanStatus,
    Polygon,
    PredictionNoise,
    Replanner,
    ReplanSettings,
    Scenario,
    ScenarioError,
    State,
    StaticGeometry,
    Vehicle,
    Waypoints,
    scenario_file,
    verify,
)
from fsto.scenario_file import from_dict, to_dict
from fsto.scenarios import paper_example

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
VALID = to_dict(paper_example())
SCHEMA = json.loads((Path(scenario_file.__file__).parent / "scenario.schema.json").read_text())


def mutate(document: object, path: list[object], value: object) -> object:
    """``document`` with the node at ``path`` (keys or indices, as far as they exist) replaced."""
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(document, dict) and document:
        key = sorted(document)[int(head) % len(document)] if isinstance(head, int) else head
        return {**document, key: mutate(document.get(key), rest, value)}  # type: ignore[call-overload]
    if isinstance(document, list) and document:
        index = int(head) % len(document) if isinstance(head, int) else 0
        return [mutate(item, rest, value) if i == index else item for i, item in enumerate(document)]
    return value


@settings(suppress_health_check=[HealthCheck.too_slow])
@given(
    path=st.lists(st.integers(0, 10) | st.sampled_from(["format", "horizon", "obstacles", "bezier", "map", "start"]), max_size=5),
    value=json_values | st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0, -1, 1e-300]),
)
def test_mutated_documents_load_or_fail_clearly(path: list[object], value: object, tmp_path_factory: object) -> None:
    document = mutate(VALID, path, value)
    try:
        scenario = from_dict(document)
    except ScenarioError as err:
        assert str(err), "an error names what is wrong"
        return
    assert isinstance(scenario, Scenario)
    # The JSON Schema accepts whatever the loader accepts.
    jsonschema.validate(document, SCHEMA)
    # Whatever loads also saves and loads back to the same scenario.
    assert from_dict(json.loads(json.dumps(to_dict(scenario)))) == scenario


@given(content=st.binary(max_size=200) | st.text(max_size=200).map(str.encode) | json_values.map(lambda v: json.dumps(v).encode()))
def test_arbitrary_files_load_or_fail_clearly(content: bytes, tmp_path_factory: object) -> None:
    path = Path(str(tmp_path_factory.mktemp("fuzz"))) / "scenario.json"
    path.write_bytes(content)
    with contextlib.suppress(ScenarioError):
        Scenario.load(path)


anything = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-(10**400), 10**400)
coordinate = st.floats(-200.0, 200.0)


@st.composite
def trajectories(draw: st.DrawFn, horizon: float) -> object:
    kind = draw(st.sampled_from(["static", "velocity", "bezier", "waypoints"]))
    if kind == "static":
        return ConstantVelocity((draw(coordinate), draw(coordinate)))
    if kind == "velocity":
        speed = st.floats(-100.0, 100.0)
        return ConstantVelocity((draw(coordinate), draw(coordinate)), (draw(speed), draw(speed)))
    if kind == "bezier":
        points = draw(st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=6))
        return Bezier(np.array(points), draw(st.floats(0.01, 10 * horizon)))
    t = sorted(draw(st.lists(st.floats(-horizon, 2 * horizon), min_size=1, max_size=6, unique=True)))
    try:
        return Waypoints(np.array(t), np.array([draw(coordinate) for _ in t]), np.array([draw(coordinate) for _ in t]))
    except ScenarioError:
        assume(False)  # times so close that the speed overflows: rejected at construction, as it should be
        raise


@st.composite
def scenarios(draw: st.DrawFn) -> Scenario:
    width, height = draw(st.floats(0.5, 400.0)), draw(st.floats(0.5, 120.0))
    horizon = draw(st.sampled_from([0.1, 1.0, 7.5, 40.0, 600.0, 3600.0]))
    bounds = MapBounds(0.0, width, 0.0, height)
    vehicle = Vehicle(
        radius=draw(st.floats(Vehicle().min_covering_radius(), 20.0)), v_max=draw(st.floats(0.01, 30.0)), discs=draw(st.integers(1, 4))
    )
    # The start's body centre G lies in the map, anywhere up to its edges.
    theta = draw(st.floats(-7.0, 7.0))
    gx, gy = (size * (1e-9 + draw(st.floats(0.0, 1.0)) * (1 - 2e-9)) for size in (width, height))
    start = State(gx - vehicle.centre_offset * math.cos(theta), gy - vehicle.centre_offset * math.sin(theta), theta)
    goal = State(draw(coordinate), draw(coordinate), draw(st.floats(-7.0, 7.0)))
    # Obstacles may sit on the start or the goal, be tiny or huge, slow or fast.
    obstacles = tuple(Obstacle(draw(st.floats(1e-3, 50.0)), draw(trajectories(horizon))) for _ in range(draw(st.integers(0, 12))))
    return Scenario(bounds, horizon, start, goal, obstacles, vehicle)


PLANNER = Planner()
# Plans cost more than parsing: a fifth of the profile's examples (40 in CI, 20,000 in the campaign).
PLAN_EXAMPLES = max(20, settings().max_examples // 5)


def plans_honestly(planner: Planner, scenario: Scenario) -> None:
    """One plan: fsto's own exception with a message, or a result that survives JSON and whose
    success the verifier confirms with the planner's own terminal-safety window."""
    try:
        result = planner.plan(scenario, budget_s=0.5)
    except FstoError as err:
        assert str(err)
        return
    assert isinstance(result.status, PlanStatus)
    assert PlanResult.from_json(result.to_json()) == result
    if result.success:
        trajectory = result.trajectory
        assert trajectory is not None
        window = planner.settings.ocp.terminal_safety
        assert verify(scenario, trajectory.t, trajectory.states, trajectory.controls, terminal_safety=window).passed


@pytest.mark.slow
@settings(max_examples=PLAN_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_plan_on_adversarial_scenarios_is_honest(scenario: Scenario) -> None:
    plans_honestly(PLANNER, scenario)


@st.composite
def static_geometry(draw: st.DrawFn, bounds: MapBounds) -> StaticGeometry:
    """Turned boxes anywhere over the map (on the start or the goal too), and sometimes a random
    occupancy map with any resolution and origin."""
    pieces = []
    for _ in range(draw(st.integers(0, 8))):
        cx, cy = draw(st.floats(bounds.x_min - 5, bounds.x_max + 5)), draw(st.floats(bounds.y_min - 5, bounds.y_max + 5))
        w, h, turn = draw(st.floats(0.01, 30.0)), draw(st.floats(0.01, 30.0)), draw(st.floats(-3.2, 3.2))
        rotation = np.array([[math.cos(turn), math.sin(turn)], [-math.sin(turn), math.cos(turn)]])
        corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2 @ rotation
        pieces.append(Polygon(corners + np.array([cx, cy])))
    maps = []
    if draw(st.booleans()):
        rows, columns = draw(st.integers(1, 30)), draw(st.integers(1, 30))
        cells = np.random.default_rng(draw(st.integers(0, 2**32 - 1))).uniform(size=(rows, columns)) < draw(st.floats(0.0, 1.0))
        origin = (draw(st.floats(-50, 50)), draw(st.floats(-50, 50)), draw(st.floats(-3.2, 3.2)))
        maps.append(OccupancyMap(cells, draw(st.floats(0.05, 3.0)), origin))
    return StaticGeometry(tuple(pieces), tuple(maps))


@pytest.mark.slow
@settings(max_examples=PLAN_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_plan_among_adversarial_static_geometry_is_honest(data: st.DataObject) -> None:
    scenario = data.draw(scenarios())
    plans_honestly(PLANNER, replace(scenario, static=data.draw(static_geometry(scenario.map))))


# Huge, tiny and subnormal magnitudes, and integers no float holds, anywhere a document has a number.
EXTREMES = [1e308, -1e308, 1e7, -1e7, 1e-300, 5e-324, -5e-324, 1e-7, 0.0, -1.0, 2**63, 10**400, -(10**5000)]


def number_paths(node: object, path: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
    """The path (keys and indices) of every number in a document."""
    if isinstance(node, dict):
        return [found for key in sorted(node) for found in number_paths(node[key], (*path, key))]
    if isinstance(node, list):
        return [found for index, item in enumerate(node) for found in number_paths(item, (*path, index))]
    return [path] if isinstance(node, (int, float)) and not isinstance(node, bool) else []


def replaced(node: object, path: tuple[object, ...], value: object) -> object:
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(node, dict):
        return {**node, head: replaced(node[head], rest, value)}  # type: ignore[index]
    assert isinstance(node, list) and isinstance(head, int)
    return [replaced(item, rest, value) if index == head else item for index, item in enumerate(node)]


@pytest.mark.slow
@settings(max_examples=PLAN_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(number_paths(VALID)), value=st.sampled_from(EXTREMES))
def test_extreme_magnitudes_anywhere_load_or_plan_honestly(path: tuple[object, ...], value: object) -> None:
    try:
        scenario = from_dict(replaced(VALID, path, value))
    except ScenarioError as err:
        # One short line that names the field, whatever the value.
        assert str(err) and len(str(err)) < 300 and "\n" not in str(err)
        return
    plans_honestly(PLANNER, scenario)


@given(count=st.integers(65, 3000))
def test_long_control_point_lists_are_refused_by_name(count: int) -> None:
    points = np.column_stack([np.linspace(0.0, 40.0, count), np.full(count, 5.0)])
    with pytest.raises(ScenarioError, match=f"bezier: has {count} control points, more than 64"):
        Bezier(points, 40.0)
    longest = Bezier(points[:64], 40.0)
    assert np.isfinite(longest.positions(np.linspace(0.0, 40.0, 81))).all() and math.isfinite(longest.speed_bound())


@given(
    fields=st.dictionaries(st.sampled_from(["horizon", "radius", "x", "theta", "v_max", "duration"]), anything, min_size=1),
)
def test_constructors_reject_non_finite_and_out_of_range_values(fields: dict[str, object]) -> None:
    try:
        vehicle = Vehicle(radius=fields.get("radius", 2.0), v_max=fields.get("v_max", 1.0))  # type: ignore[arg-type]
        start = State(fields.get("x", 0.0), 5.0, fields.get("theta", 0.0))  # type: ignore[arg-type]
        obstacle = Obstacle(1.0, Bezier(np.array([[1.0, 1.0], [2.0, 2.0]]), fields.get("duration", 40.0)))  # type: ignore[arg-type]
        scenario = Scenario(MapBounds(0, 40, 0, 10), fields.get("horizon", 40.0), start, State(40, 5), (obstacle,), vehicle)  # type: ignore[arg-type]
    except ScenarioError as err:
        assert str(err)
        return
    assert math.isfinite(scenario.horizon) and scenario.horizon > 0 and math.isfinite(scenario.start.x)


TERMINAL_PLANNER = Planner(PlannerSettings(ocp=OcpSettings(terminal_safety=5.0)))


@pytest.mark.slow
@settings(max_examples=max(10, PLAN_EXAMPLES // 2), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_terminal_safe_plans_on_adversarial_scenarios_are_honest(scenario: Scenario) -> None:
    plans_honestly(TERMINAL_PLANNER, scenario)


# Without the CasADi fallbacks, whose builds take seconds for every obstacle count drawn: the
# closed loop's honesty does not hang on which solver planned a cycle.
REPLANNER = Replanner(PlannerSettings(ocp=OcpSettings(fallback=())))


@pytest.mark.slow
@settings(max_examples=max(10, PLAN_EXAMPLES // 4), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), st.integers(1, 40), st.floats(0.0, 2.0))
def test_closed_loop_runs_on_adversarial_scenarios_are_honest(scenario: Scenario, elements: int, noise: float) -> None:
    period = scenario.horizon / REPLANNER.planner.elements_for(scenario) * elements
    REPLANNER.replan = ReplanSettings(period=period, duration=3 * period, noise=PredictionNoise(noise), budget_s=0.3)
    try:
        run = REPLANNER.run(scenario)
    except FstoError as err:
        assert str(err)
        return
    executed = run.executed
    assert len(run.cycles) == 3 and len(executed.t) == 3 * elements + 1
    assert np.isfinite(executed.states).all()
    if scenario.obstacles:
        assert run.certified_clearance is not None
        # Whatever the planner did, "safe" is judged against the true motion: the brute-force
        # clearance can only be larger than the certified bound.
        assert trajectory_clearance(scenario, executed, step=executed.t[-1] / 20_000) >= run.certified_clearance - 1e-9
