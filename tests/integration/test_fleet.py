"""Fleets: prioritized planning, the order rule, kept plans, and pairs checked independently."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import fsto
from brute_force import exact_motion
from fsto import MapBounds, Planner, PlanStatus, ScenarioError, State
from fsto.fleet import Fleet, FleetStatus, FleetVehicle, footprint_obstacles, independent, plan_fleet, verify_fleet
from fsto.scenarios import warehouse_fleet

HEAD_ON = Fleet(
    MapBounds(0.0, 40.0, 0.0, 10.0),
    40.0,
    (FleetVehicle(State(0.0, 5.0), State(40.0, 5.0)), FleetVehicle(State(40.0, 5.0, math.pi), State(0.0, 5.0))),
)


def dense_pair_clearance(fleet: Fleet, results: tuple[fsto.PlanResult | None, ...], step: float = 2e-3) -> float:
    """The least distance between the footprint discs of any two vehicles, less their radii, along
    the exact motions sampled every ``step`` (brute force, sharing nothing with the verifier)."""
    motions = []
    for member, result in zip(fleet.vehicles, results):
        assert result is not None and result.trajectory is not None
        trajectory = result.trajectory
        times, states = exact_motion(trajectory.t, trajectory.states[0], trajectory.controls, member.vehicle.wheelbase, step)
        offsets, radius = member.vehicle.footprint()
        discs = [np.column_stack([states[:, 0] + d * np.cos(states[:, 2]), states[:, 1] + d * np.sin(states[:, 2])]) for d in offsets]
        motions.append((times, discs, radius))
    least = math.inf
    for i in range(len(motions)):
        for j in range(i + 1, len(motions)):
            (ti, di, ri), (tj, dj, rj) = motions[i], motions[j]
            for a in di:
                for b in dj:
                    bx, by = np.interp(ti, tj, b[:, 0]), np.interp(ti, tj, b[:, 1])
                    least = min(least, float(np.hypot(a[:, 0] - bx, a[:, 1] - by).min()) - ri - rj)
    return least


def test_two_vehicles_head_on_pass_each_other_where_alone_they_collide() -> None:
    result = plan_fleet(HEAD_ON)
    assert result.status is FleetStatus.SUCCESS and result.order == (0, 1) and result.rounds == 1
    assert all(v is not None and v.passed for v in result.verifications)
    assert dense_pair_clearance(HEAD_ON, result.results) >= 0.0
    alone = independent(HEAD_ON)
    assert all(r.success for r in alone)
    assert all(v is not None and v.failures == ("collision",) for v in verify_fleet(HEAD_ON, alone))
    assert dense_pair_clearance(HEAD_ON, alone) < -1.0


class RefusingPlanner:
    """Plans as fsto does, but vehicle ``refused`` (by its start) fails while other vehicles are in
    its problem: the order rule's test without the physics that make a vehicle fail."""

    def __init__(self, fleet: Fleet, refused: int) -> None:
        self.planner, self.start = Planner(), fleet.vehicles[refused].start
        self.calls: list[tuple[float, int]] = []
        self.external = len(fleet.obstacles)

    def plan(self, scenario: fsto.Scenario, *, budget_s: float | None = None) -> fsto.PlanResult:
        self.calls.append((scenario.start.x, len(scenario.obstacles)))
        result = self.planner.plan(scenario, budget_s=budget_s)
        if scenario.start == self.start and len(scenario.obstacles) > self.external:
            return replace(result, status=PlanStatus.NLP_FAILED)
        return result


def test_a_failed_vehicle_moves_to_the_front_and_the_others_keep_clear_plans() -> None:
    fleet = Fleet(
        MapBounds(0.0, 60.0, 0.0, 20.0),
        40.0,
        (
            FleetVehicle(State(0.0, 10.0), State(40.0, 10.0)),
            FleetVehicle(State(20.0, 17.0), State(28.0, 17.0)),
            FleetVehicle(State(50.0, 2.0), State(58.0, 2.0)),
        ),
    )
    planner = RefusingPlanner(fleet, refused=1)
    result = plan_fleet(fleet, planner)  # type: ignore[arg-type]
    assert result.status is FleetStatus.SUCCESS and result.order == (1, 0, 2) and result.rounds == 2
    # Vehicle 0 was planned once: its first plan stays clear of vehicle 1's and is kept.
    assert [x for x, _ in planner.calls] == [0.0, 20.0, 20.0, 50.0]
    assert dense_pair_clearance(fleet, result.results) >= 0.0
    # With one round only, the fleet fails at vehicle 1 and vehicle 2 is never planned.
    once = plan_fleet(fleet, RefusingPlanner(fleet, refused=1), max_rounds=1)  # type: ignore[arg-type]
    assert once.status is FleetStatus.VEHICLE_FAILED and once.results[2] is None


def test_every_warehouse_fleet_success_is_clear_pair_by_pair() -> None:
    planner = Planner()
    successes = 0
    for seed in range(3):
        fleet = warehouse_fleet(4, 5, seed)
        result = plan_fleet(fleet, planner)
        if result.success:
            successes += 1
            assert dense_pair_clearance(fleet, result.results, step=5e-3) >= 0.0
    assert successes >= 2


def test_a_fleet_of_one_is_its_scenario_and_bad_fleets_are_refused() -> None:
    single = Fleet(HEAD_ON.map, 40.0, HEAD_ON.vehicles[:1])
    result = plan_fleet(single)
    alone = Planner().plan(single.scenario(0))
    assert result.success and result.results[0] is not None and result.results[0].stage2.cost == alone.stage2.cost
    with pytest.raises(ScenarioError, match="needs at least one vehicle"):
        Fleet(HEAD_ON.map, 40.0, ())
    with pytest.raises(ScenarioError, match=r"vehicles\[1\].start"):
        Fleet(HEAD_ON.map, 40.0, (HEAD_ON.vehicles[0], FleetVehicle(State(90.0, 5.0), State(0.0, 5.0))))


def test_a_footprint_obstacle_covers_the_disc_between_its_samples() -> None:
    result = fsto.plan(HEAD_ON.scenario(0))
    assert result.trajectory is not None
    vehicle = HEAD_ON.vehicles[0].vehicle
    (obstacle,) = footprint_obstacles(vehicle, result.trajectory)
    times = np.linspace(0.0, 40.0, 20_001)
    states = result.trajectory.sample(times)
    offset, radius = vehicle.footprint()[0][0], vehicle.footprint()[1]
    centre = np.column_stack([states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])])
    assert float(np.hypot(*(obstacle.trajectory.positions(times) - centre).T).max()) <= obstacle.radius - radius + 1e-9


def test_the_fleet_file_round_trips_names_its_errors_and_fits_its_schema(tmp_path: Path) -> None:
    import json

    import jsonschema
    from referencing import Registry, Resource

    from fsto import scenario_file

    fleet = warehouse_fleet(3, 2, 0)
    fleet.save(tmp_path / "fleet.json")
    assert Fleet.load(tmp_path / "fleet.json") == fleet
    document = json.loads((tmp_path / "fleet.json").read_text())
    folder = Path(scenario_file.__file__).parent
    schemas = {name: json.loads((folder / name).read_text()) for name in ("scenario.schema.json", "fleet.schema.json")}
    registry = Registry().with_resource("urn:fsto:scenario:2", Resource.from_contents(schemas["scenario.schema.json"]))
    validator = jsonschema.Draft202012Validator(schemas["fleet.schema.json"], registry=registry)
    validator.validate(document)
    document["vehicles"][1]["goal"]["v"] = 5.0
    (tmp_path / "bad.json").write_text(json.dumps(document))
    with pytest.raises(ScenarioError, match=r"vehicles\[1\]\.goal\.v: \|5\.0\| exceeds the vehicle bound") as info:
        Fleet.load(tmp_path / "bad.json")
    assert info.value.file == str(tmp_path / "bad.json")
    del document["vehicles"][1]["goal"]["v"]
    document["vehicles"][1]["speed"] = 1
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(document)
    with pytest.raises(ScenarioError, match=r"vehicles\[1\]\.speed: unknown key"):
        scenario_file.fleet_from_dict(document)


def test_fsto_fleet_plans_writes_and_counts_the_baselines_collisions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fsto.cli import main

    HEAD_ON.save(tmp_path / "head_on.json")
    assert main(["fleet", str(tmp_path / "head_on.json"), "--baseline", "--output", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "fleet of 2: success" in out and "vehicle 1: success" in out and "against the others: clear" in out
    assert "baseline, each planned alone: 2 of 2 verified alone, 2 run into another vehicle" in out
    assert fsto.PlanResult.load(tmp_path / "out" / "result-1.json").success
    from PIL import Image

    with Image.open(tmp_path / "out" / "fleet.gif") as animation:
        assert animation.n_frames == 61  # both vehicles and the map, frame by frame
    assert (tmp_path / "out" / "fleet.png").stat().st_size > 0
    # Then in closed loop: every vehicle on a new plan each cycle, and safe.
    assert main(["fleet", str(tmp_path / "head_on.json"), "--period", "4", "--duration", "20"]) == 0
    out = capsys.readouterr().out
    assert "closed loop every 4 s, order [0, 1]: safe" in out and "vehicle 1: 5 of 5 cycles on a new plan" in out
    # The outputs are there now: without --force the command refuses before planning.
    assert main(["fleet", str(tmp_path / "head_on.json"), "--output", str(tmp_path / "out")]) == 9


def test_a_fleet_in_closed_loop_replans_warm_and_its_executed_motions_stay_apart() -> None:
    from fsto import ReplanSettings
    from fsto.replan import FleetReplanner

    run = FleetReplanner(replan=ReplanSettings(period=2.0, duration=40.0)).run(HEAD_ON)
    assert run.safe and run.order == (0, 1) and [len(r.cycles) for r in run.runs] == [20, 20]
    # Every cycle after the first replans warm from the previous plan, and every plan verifies.
    assert all(c.executed == "plan" for r in run.runs for c in r.cycles)
    assert sum(c.warm for r in run.runs for c in r.cycles) >= 36
    executed = tuple(
        replace(fsto.plan(HEAD_ON.scenario(0)), trajectory=r.executed) for r in run.runs
    )  # results carrying the executed motions, for the dense check
    assert dense_pair_clearance(HEAD_ON, executed) >= 0.0
    for r in run.runs:
        assert r.certified_clearance is not None and r.certified_clearance >= 0.0
