"""Scenario model, file format and generators."""

import copy
import dataclasses
import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fsto.model as model
import fsto.scenario_file as scenario_file
from fsto.model import Bezier, ConstantVelocity, MapBounds, Obstacle, Samples, Scenario, ScenarioError, Shifted, State, Vehicle, Waypoints
from fsto.scenarios import paper_example, table2_case

SCHEMA = json.loads((Path(scenario_file.__file__).parent / "scenario.schema.json").read_text())
EXAMPLE = {
    "format": "fsto.scenario/1",
    "horizon": 40.0,
    "map": {"x_min": 0, "x_max": 40, "y_min": 0, "y_max": 10},
    "vehicle": {"radius": 2.0},
    "start": {"x": 0, "y": 5, "theta": 0, "v": 0, "phi": 0, "a": 0, "omega": 0},
    "goal": {"x": 40, "y": 5},
    "obstacles": [
        {"radius": 0.8, "bezier": [[3, 1], [20, 9], [25, 2], [39, 8]]},
        {"radius": 0.6, "waypoints": {"t": [0, 20, 40], "x": [10, 15, 30], "y": [0, 5, 10]}},
        {"radius": 0.5, "position": [30, 2], "velocity": [-0.5, 0.1]},
        {"radius": 1.0, "position": [20, 8]},
        {"radius": 0.7, "samples": {"t": [0, 1, 2], "x": [5, 6, 7], "y": [5, 5, 5]}},
    ],
}


def test_example_document_loads_and_round_trips(tmp_path: Path) -> None:
    jsonschema.validate(EXAMPLE, SCHEMA)
    scenario = scenario_file.from_dict(EXAMPLE)
    kinds = [type(o.trajectory) for o in scenario.obstacles]
    assert kinds == [Bezier, Waypoints, ConstantVelocity, ConstantVelocity, Samples]
    path = tmp_path / "s.json"
    scenario.save(path)
    jsonschema.validate(json.loads(path.read_text()), SCHEMA)
    assert Scenario.load(path) == scenario


@pytest.mark.parametrize(
    ("edit", "path", "message"),
    [
        (lambda d: d.update(format="fsto.scenario/3"), "format", "must be one of"),
        (lambda d: d.update(static={"polygons": []}), "static", "needs format 'fsto.scenario/2'"),
        (
            lambda d: d.update(format="fsto.scenario/2", static={"polygons": [[[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]]]}),
            "static.polygons[0].vertices",
            "not convex: the outline turns the other way at vertex 2",
        ),
        (
            lambda d: d.update(format="fsto.scenario/2", static={"polygons": [[[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0]]]}),
            "static.polygons[1].vertices",
            "from 3",
        ),
        (lambda d: d.update(format="fsto.scenario/2", static={"walls": []}), "static.walls", "unknown key"),
        (lambda d: d.update(format="fsto.scenario/2", static={"maps": [{"yaml": "missing.yaml"}]}), "static.maps[0].yaml", "cannot read"),
        (
            lambda d: d.update(format="fsto.scenario/2", static={"maps": [{"resolution": 0.5, "rows": ["..#", ".x."]}]}),
            "static.maps[0].rows[1]",
            "'#' and '.' only",
        ),
        (
            lambda d: d.update(format="fsto.scenario/2", static={"maps": [{"resolution": 0, "rows": ["..#"]}]}),
            "static.maps[0].resolution",
            "must be > 0",
        ),
        (lambda d: d.update(extra=1), "extra", "unknown key"),
        (lambda d: d["obstacles"][2].update(velocity="fast"), "obstacles[2].velocity", "must hold numbers only"),
        (lambda d: d["obstacles"][2].update(speed=[1, 1]), "obstacles[2].speed", "unknown key"),
        (lambda d: d["obstacles"][0].update(radius=-1), "obstacles[0].radius", "must be > 0"),
        (lambda d: d["obstacles"][0].update(radius=0), "obstacles[0].radius", "must be > 0"),
        (lambda d: d["obstacles"][0].update(bezier=[[1, 2]]), "obstacles[0].bezier", "at least 2 control points"),
        (lambda d: d["obstacles"][1]["waypoints"].update(t=[0, 20, 20]), "obstacles[1].waypoints.t", "must be increasing"),
        (lambda d: d.update(horizon=0), "horizon", "> 0"),
        (lambda d: d.update(horizon=float("nan")), "horizon", "> 0"),
        (lambda d: d["map"].update(x_max=-1), "map.x_max", "must exceed x_min"),
        (lambda d: d["start"].update(x=50), "start", "outside the map"),
        (lambda d: d["start"].update(v=2.0), "start.v", "exceeds the vehicle bound"),
        (lambda d: d["goal"].update(y=float("inf")), "goal.y", "must be finite"),
        (lambda d: d["vehicle"].update(radius="big"), "vehicle.radius", "must be a number"),
        (lambda d: d.pop("goal"), "goal", "is required"),
        (lambda d: d["obstacles"][3].update(bezier=[[0, 0], [1, 1]]), "obstacles[3]", "exactly one of"),
    ],
)
def test_invalid_documents_name_the_field(edit, path: str, message: str) -> None:  # type: ignore[no-untyped-def]
    document = copy.deepcopy(EXAMPLE)
    edit(document)
    with pytest.raises(ScenarioError, match=message) as info:
        scenario_file.from_dict(document)
    assert info.value.path == path
    assert isinstance(info.value, ValueError)
    # The schema checks structure and signs; ordering, the map and the bounds are checked in code.
    semantic = {
        "horizon",
        "start",
        "start.v",
        "map.x_max",
        "goal.y",
        "obstacles[1].waypoints.t",
        "static.polygons[0].vertices",
        "static.maps[0].yaml",
    }
    if path not in semantic:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(document, SCHEMA)


def test_unreadable_files_give_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        Scenario.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ScenarioError, match="not valid JSON"):
        Scenario.load(bad)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ScenarioError):
        Scenario.load(deep)


def test_vehicle_defaults_are_table_one() -> None:
    vehicle = Vehicle()
    assert (vehicle.wheelbase, vehicle.radius, vehicle.v_max, vehicle.phi_max, vehicle.omega_max) == (1.414, 2.0, 1.0, 0.35, 0.3)
    assert vehicle.centre_offset == pytest.approx(0.707)
    assert vehicle.min_covering_radius() == pytest.approx(np.hypot(1.414, 0.707))
    with pytest.raises(ScenarioError, match=r"vehicle\.width"):
        Vehicle(width=-1.0)
    for discs in (0, 9, 1.5, True):
        with pytest.raises(ScenarioError, match=r"vehicle\.discs"):
            Vehicle(discs=discs)  # type: ignore[arg-type]
    # A covering circle smaller than the body would let its corners into obstacles.
    with pytest.raises(ScenarioError, match=r"vehicle.radius: 1.5 m does not cover .* at least 1.5809 m"):
        Vehicle(radius=1.5)
    assert Vehicle(radius=vehicle.min_covering_radius()).radius == vehicle.min_covering_radius()


@given(
    st.floats(0.1, 5),
    st.floats(0.05, 3),
    st.floats(0.05, 3),
    st.floats(0.1, 4),
    st.integers(2, 8),
    st.floats(0, 1),
    st.floats(0, 1),
)
def test_footprint_discs_cover_the_body_and_no_more_than_needed(
    wheelbase: float, front: float, rear: float, width: float, discs: int, u: float, w: float
) -> None:
    covering = math.hypot((wheelbase + front + rear) / 2, width / 2)
    vehicle = Vehicle(wheelbase=wheelbase, front_hang=front, rear_hang=rear, width=width, radius=covering, discs=discs)
    offsets, radius = vehicle.footprint()
    assert len(offsets) == discs and radius < vehicle.min_covering_radius()
    # Any point of the body (in P's frame) lies in some disc; a corner lies on its disc's edge.
    along, across = -rear + u * vehicle.length, (w - 0.5) * width
    assert np.hypot(along - offsets, across).min() <= radius + 1e-9
    assert np.hypot(-rear - offsets[0], width / 2) == pytest.approx(radius)


def test_trajectories_match_closed_forms() -> None:
    bezier = Bezier([[3, 1], [20, 9], [25, 2], [39, 8]], 40.0)
    assert bezier.positions([0.0, 40.0, 50.0]).tolist() == [[3, 1], [39, 8], [39, 8]]
    mid = bezier.positions(np.array([20.0]))[0]
    assert mid == pytest.approx((np.array([3, 1]) + 3 * np.array([20, 9]) + 3 * np.array([25, 2]) + np.array([39, 8])) / 8)
    moving = ConstantVelocity((30.0, 2.0), (-0.5, 0.1))
    assert moving.positions([10.0])[0] == pytest.approx([25.0, 3.0])
    waypoints = Waypoints([0, 20, 40], [10, 15, 30], [0, 5, 10])
    assert waypoints.positions([10.0, 60.0, -1.0]).tolist() == [[12.5, 2.5], [30, 10], [10, 0]]


@st.composite
def moving(draw: st.DrawFn) -> tuple[object, float]:
    """An obstacle trajectory of any kind, and a horizon over which to sample it."""
    horizon = draw(st.floats(1.0, 100.0))
    kind = draw(st.sampled_from(["bezier", "waypoints", "shifted"]))
    points = draw(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=2, max_size=7))
    if kind == "waypoints":
        times = np.sort(draw(st.lists(st.floats(-10.0, horizon + 10), min_size=len(points), max_size=len(points), unique=True)))
        if (np.diff(times) < 1e-2).any():
            times = np.linspace(-10.0, horizon + 10, len(points))
        return Waypoints(times, [p[0] for p in points], [p[1] for p in points]), horizon
    # Béziers that stop before the horizon, at it, or after it.
    curve = Bezier(points, draw(st.floats(0.1, 2.0)) * horizon)
    if kind == "shifted":
        return Shifted(curve, draw(st.floats(0.0, horizon)), (draw(st.floats(-3, 3)), draw(st.floats(-3, 3)))), horizon
    return curve, horizon


@given(moving(), st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_speed_and_chord_bounds_hold(case: tuple[object, float], pieces: int, seed: int) -> None:
    """Between any two sample times, the path stays within its chord error bound of the chord,
    also across the instants where it stops, starts or turns (a shared sample grid need not hold them)."""
    trajectory, horizon = case
    t = np.linspace(0.0, horizon, 20001)
    p = trajectory.positions(t)  # type: ignore[attr-defined]
    speeds = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert speeds.max() <= trajectory.speed_bound() * (1 + 1e-9) + 1e-9  # type: ignore[attr-defined]
    cuts = np.sort(np.random.default_rng(seed).uniform(0.0, horizon, pieces - 1))
    samples = np.concatenate([[0.0], cuts, [horizon]])
    errors = trajectory.chord_errors(samples[:-1], samples[1:])  # type: ignore[attr-defined]
    at = trajectory.positions(samples)  # type: ignore[attr-defined]
    interval = np.clip(np.searchsorted(samples, t, side="right") - 1, 0, pieces - 1)
    share = ((t - samples[interval]) / np.maximum(samples[interval + 1] - samples[interval], 1e-300))[:, None]
    chord = at[interval] + share * (at[interval + 1] - at[interval])
    assert (np.linalg.norm(chord - p, axis=1) <= errors[interval] * (1 + 1e-9) + 1e-9).all()


@st.composite
def scenarios(draw: st.DrawFn) -> Scenario:
    number = st.floats(-100, 100, allow_nan=False)
    x_min, y_min = draw(number), draw(number)
    bounds = MapBounds(x_min, x_min + draw(st.floats(1, 100)), y_min, y_min + draw(st.floats(1, 100)))
    horizon = draw(st.floats(0.1, 1000))
    obstacles = []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["bezier", "waypoints", "samples", "position"]))
        if kind == "bezier":
            trajectory: object = Bezier(
                draw(st.lists(st.tuples(number, number), min_size=2, max_size=5)), draw(st.sampled_from([horizon, 7.5]))
            )
        elif kind == "position":
            trajectory = ConstantVelocity((draw(number), draw(number)), (draw(number), draw(number)))
        else:
            # Quarter seconds apart at least: closer times overflow the speed and are rejected.
            times = sorted(k / 4 for k in draw(st.lists(st.integers(0, 4000), min_size=1, max_size=5, unique=True)))
            cls = Waypoints if kind == "waypoints" else Samples
            trajectory = cls(times, [draw(number) for _ in times], [draw(number) for _ in times])
        obstacles.append(Obstacle(draw(st.floats(0.01, 10)), trajectory))  # type: ignore[arg-type]
    width = draw(st.floats(0.1, 5))
    vehicle = Vehicle(width=width, radius=max(2.0, math.hypot(1.414, width / 2)), discs=draw(st.integers(1, 8)))
    # The body's centre G lies in the map (kept off its edges so that rounding keeps it there).
    theta = draw(number)
    gx, gy = draw(st.floats(bounds.x_min + 1e-6, bounds.x_max - 1e-6)), draw(st.floats(bounds.y_min + 1e-6, bounds.y_max - 1e-6))
    start = State(gx - vehicle.centre_offset * math.cos(theta), gy - vehicle.centre_offset * math.sin(theta), theta)
    return Scenario(bounds, horizon, start, State(draw(number), draw(number)), tuple(obstacles), vehicle)


@given(
    scenarios(),
    st.lists(st.tuples(st.booleans(), st.sampled_from([0.0, 2.5]), st.floats(-1, 1)), min_size=4, max_size=4),
    st.lists(st.floats(-10, 1100), max_size=6),
)
def test_obstacle_positions_are_each_obstacles_own(scenario: Scenario, shifts: list[tuple[bool, float, float]], times: list[float]) -> None:
    # Bézier curves of one degree and duration seen from one clock share a basis: the positions
    # must still be each trajectory's own, bit for bit.
    obstacles = tuple(
        Obstacle(o.radius, Shifted(o.trajectory, start, (drift, 0.0)) if shifted else o.trajectory)
        for o, (shifted, start, drift) in zip(scenario.obstacles, shifts)
    )
    scenario = dataclasses.replace(scenario, obstacles=obstacles)
    for t in (np.array(times), np.array(times[:1] or [3.0]).reshape(()), np.array(times).reshape(-1, 1)):
        expected = np.stack([o.trajectory.positions(t) for o in obstacles]) if obstacles else np.empty((0, *t.shape, 2))
        assert np.array_equal(scenario.obstacle_positions(t), expected)


@pytest.mark.slow
@given(scenarios())
def test_round_trip_is_exact(scenario: Scenario) -> None:
    document = json.loads(json.dumps(scenario_file.to_dict(scenario)))
    jsonschema.validate(document, SCHEMA)
    assert scenario_file.from_dict(document) == scenario


def test_generators_are_reproducible() -> None:
    first = paper_example(0).obstacles[0]
    assert first.trajectory.points[0].tolist() == [25.478467492858172, 2.697867137638703]  # type: ignore[union-attr]
    assert first.radius == 0.7718124957327115
    assert paper_example(5) == paper_example(5) and paper_example(5) != paper_example(6)
    for n in range(1, 11):
        case = table2_case(n, seed=n)
        assert len(case.obstacles) == n
        for obstacle in case.obstacles:
            p0 = obstacle.trajectory.positions([0.0])[0]
            assert np.hypot(p0[0] - 0.707, p0[1] - 5.0) > 2.0 + obstacle.radius


@st.composite
def mixed_obstacles(draw: st.DrawFn) -> list[Obstacle]:
    """Béziers of degree 1 to 5 on a few durations (so that several share a group), the same
    shifted with a drift or not, constant velocities and waypoints, in any order."""
    coordinate = st.floats(-50, 50, allow_nan=False)
    obstacles = []
    for _ in range(draw(st.integers(1, 12))):
        kind = draw(st.sampled_from(["bezier", "shifted", "constant", "waypoints"]))
        if kind in ("bezier", "shifted"):
            points = draw(st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=6))
            trajectory: object = Bezier(points, duration=draw(st.sampled_from([10.0, 40.0, 55.5])))
            if kind == "shifted":
                drift = draw(st.sampled_from([(0.0, 0.0), (0.3, -0.4)]))
                trajectory = Shifted(trajectory, start=draw(st.sampled_from([0.0, 1.5])), drift=drift)
        elif kind == "constant":
            trajectory = ConstantVelocity(draw(st.tuples(coordinate, coordinate)), draw(st.tuples(coordinate, coordinate)))
        else:
            trajectory = Waypoints([0.0, 5.0, 20.0], [0.0, 3.0, 1.0], [0.0, -2.0, 4.0])
        obstacles.append(Obstacle(0.5, trajectory))  # type: ignore[arg-type]
    return obstacles


@given(mixed_obstacles(), st.lists(st.floats(-5, 70), min_size=2, max_size=30, unique=True))
def test_the_scenario_bounds_every_obstacle_as_its_trajectory_does(obstacles: list[Obstacle], times: list[float]) -> None:
    scenario = Scenario(MapBounds(-60, 60, -60, 60), 40.0, State(0, 0), State(10, 0), tuple(obstacles))
    speeds = [o.trajectory.speed_bound() for o in obstacles]
    accelerations = [o.trajectory.acceleration_bound() for o in obstacles]
    # The same arithmetic, to the bit, whichever obstacles share an array operation.
    assert scenario.obstacle_speed_bounds().tolist() == speeds
    assert scenario.obstacle_acceleration_bounds().tolist() == accelerations
    # Intervals within the curves' smooth stretch or past it, across breakpoints or not.
    for samples in (np.sort(times), np.linspace(0.0, 10.0, len(times))):
        errors = scenario.obstacle_chord_errors(samples[:-1], samples[1:])
        np.testing.assert_array_equal(errors, np.array([o.trajectory.chord_errors(samples[:-1], samples[1:]) for o in obstacles]))


@given(st.integers(0, 3), st.integers(1, 6), st.floats(1e-3, 1e6), st.integers(0, 2**32 - 1))
def test_lengths_are_np_linalg_norm_to_the_bit(rows: int, columns: int, scale: float, seed: int) -> None:
    vectors = np.random.default_rng(seed).normal(scale=scale, size=(rows, columns, 2))
    for shaped in (vectors, vectors[:, ::-1], vectors.transpose(1, 0, 2)):
        assert np.array_equal(model.lengths(shaped), np.linalg.norm(shaped, axis=-1))
