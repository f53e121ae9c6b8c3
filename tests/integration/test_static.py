"""Plans among static geometry: walls, shelves and maps, in both stages and the verifier."""

from __future__ import annotations

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import fsto
from brute_force import motion_static_clearance, trajectory_clearance
from fsto import OccupancyMap, OcpSettings, Planner, PlannerSettings, PlanStatus, Polygon, StaticGeometry, verify
from fsto.ocp import ROOT_SMOOTHING, OcpSolution, TrajectoryProblem, polygon_row
from fsto.rough import occupancy_of, rough_plan
from fsto.scenarios import table2_case, warehouse_case, warehouse_static

WALL = StaticGeometry((Polygon.box(19.0, 0.0, 21.0, 5.0), Polygon([[30.0, 10.0], [32.0, 7.0], [34.0, 10.0]])))


def test_stage1_keeps_the_grown_pieces_out_of_every_layer_and_rasterizes_them_once() -> None:
    scenario = replace(table2_case(0, 0), static=WALL)
    occupancy = occupancy_of(scenario).to_numpy()
    grid = occupancy_of(scenario).grid
    xs, ys = np.meshgrid(grid.xs(), grid.ys())
    # Swept: the covering circle and half the longest move (a diagonal of the 1 m grid).
    growth = scenario.vehicle.radius + math.sqrt(2) / 2
    near = WALL.distance(xs, ys).min(axis=-1) <= growth
    assert (occupancy[:, near]).all() and not occupancy[:, ~near].any()
    assert len(WALL._rasters) == 1  # one layer for this grid and ego, whatever the plans
    rough_plan(scenario)
    rough_plan(replace(scenario, start=fsto.State(0.0, 4.5)))
    assert len(WALL._rasters) == 2  # a start between the nodes shifts the grid


def test_the_casadi_row_takes_the_riccati_rows_values() -> None:
    # The row's three regions: near a vertex, along an edge, inside.
    polygon = Polygon([[0.0, 0.0], [3.0, -1.0], [4.0, 2.0], [1.0, 3.0]])
    point = ca.SX.sym("point", 2)
    required = 0.8
    row = ca.Function("row", [point], [polygon_row(point[0], point[1], ca.DM(polygon.vertices), ca.DM(polygon.normals), required)])
    floor = math.sqrt(required**2 + ROOT_SMOOTHING)
    for x, y in [(-1.0, -1.0), (2.0, 4.0), (5.0, 0.5), (2.0, 1.0), (0.5, 0.2)]:
        distance = float(polygon.distance([[x, y]])[0])
        expected = math.sqrt(distance**2 + ROOT_SMOOTHING) - floor if distance > 0 else distance + math.sqrt(ROOT_SMOOTHING) - floor
        assert float(row([x, y])) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(("solver", "cost"), [("riccati", 310.41), ("fatrop", 310.41)])
def test_a_plan_round_the_wall_verifies_with_either_solver(solver: str, cost: float) -> None:
    scenario = replace(table2_case(3, 0), static=WALL)
    result = Planner(PlannerSettings(ocp=OcpSettings(solver=solver, fallback=()))).plan(scenario)  # type: ignore[arg-type]
    assert result.status is PlanStatus.SUCCESS and result.stage2 is not None and result.trajectory is not None
    assert result.verification is not None and result.verification.static_clearance is not None
    assert result.verification.static_clearance >= 0.0
    trajectory = result.trajectory
    assert motion_static_clearance(scenario, trajectory.t, trajectory.states[0], trajectory.controls, 2e-3) >= 0.0
    # The way round the wall each solver finds from the rough path, as measured for this case:
    # the same local optimum over the top of the wall.
    assert result.stage2.cost == pytest.approx(cost, abs=0.01)


def test_a_plan_that_ignores_a_wall_fails_verification() -> None:
    scenario = table2_case(3, 0)
    trajectory = fsto.plan(scenario).trajectory
    assert trajectory is not None
    walled = replace(scenario, static=StaticGeometry((Polygon.box(15.0, 0.0, 16.0, 10.0),)))
    report = verify(walled, trajectory.t, trajectory.states, trajectory.controls)
    assert report.failures == ("static collision",) and report.static_clearance is not None and report.static_clearance < 0


def test_every_warehouse_success_passes_an_independent_dense_check() -> None:
    planner = Planner()
    statuses = []
    for seed in range(6):
        scenario = warehouse_case(10, seed)
        result = planner.plan(scenario)
        statuses.append(result.status)
        if result.success:
            trajectory = result.trajectory
            assert trajectory is not None
            assert motion_static_clearance(scenario, trajectory.t, trajectory.states[0], trajectory.controls, 5e-3) >= 0.0
            assert trajectory_clearance(scenario, trajectory, step=5e-3) >= 0.0
    assert statuses.count(PlanStatus.SUCCESS) >= 5, statuses


def test_a_solve_through_a_piece_that_joins_runs_again_from_the_guess() -> None:
    # Stage 2 first keeps the 8 pieces near the rough path; its solution runs 1.25 m deep through
    # a ninth. Resumed from inside that piece with its rows, the solve ended 1.1 m deep, after every
    # retry too; from the rough path's guess it goes round.
    result = Planner().plan(warehouse_case(10, 136))
    assert result.status is PlanStatus.SUCCESS and result.stage1.retries == 0, result.summary()


def test_a_solve_that_pieces_join_clear_of_its_solution_resumes_from_its_multipliers(monkeypatch: pytest.MonkeyPatch) -> None:
    # Stage 2 first keeps the 5 pieces near the rough path; its solution comes within the margin
    # of a sixth, clear of it. The next solve starts from that solution and its duals, matched row
    # by row, the sixth piece's rows on the central path, and stays at that solution; from the
    # solution alone it takes longer and ends at a costlier one.
    solves: list[tuple[tuple[object, ...], OcpSolution]] = []
    once = TrajectoryProblem._riccati_once

    def recorded(*args: object) -> OcpSolution:
        solution = once(*args)  # type: ignore[arg-type]
        solves.append((args, solution))
        return solution

    monkeypatch.setattr(TrajectoryProblem, "_riccati_once", recorded)
    result = Planner().plan(warehouse_case(10, 45))
    assert result.success and len(solves) == 2, result.summary()
    (_, first), (args, warm) = solves
    states, duals = args[3], args[5]
    assert duals == (first.duals, 0) and np.array_equal(states, first.states)
    cold = once(*args[:5], None, *args[6:])  # type: ignore[arg-type]
    assert warm.converged and cold.converged
    assert warm.iterations < cold.iterations, (warm.iterations, cold.iterations)
    assert warm.cost == pytest.approx(first.cost, rel=1e-6) and warm.cost < cold.cost


def test_the_warehouse_is_seeded_and_its_starts_and_goals_are_clear() -> None:
    for seed in range(20):
        scenario = warehouse_case(10, seed)
        assert scenario == warehouse_case(10, seed) and len(scenario.obstacles) == 10
        for state in (scenario.start, scenario.goal):
            gx, gy = state.centre(scenario.vehicle.centre_offset)
            # The covering circle stands clear of every piece at the start and the goal.
            assert scenario.static.distance(gx, gy).min() > scenario.vehicle.radius
    static = warehouse_static(0)
    assert len(static.polygons) == 8 and len(static.maps) == 1 and static.maps[0].occupied.shape == (80, 120)
    assert static.maps[0].occupied.sum() == 2 * 120 + 2 * 78 + 5 * 4  # walls and five of the eight pillars


def test_a_map_read_from_a_file_plans_like_the_same_map_in_memory(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from fsto.map_file import save_map

    cells = np.zeros((20, 80), dtype=bool)
    cells[10:20, 38:42] = True  # a wall 2 m thick from the bottom to y = 5, 0.25 m cells
    grid = OccupancyMap(cells, 0.25, (10.0, 0.0, 0.0))
    save_map(grid, tmp_path / "map.yaml")
    scenario = replace(table2_case(2, 1), static=StaticGeometry((), (grid,)))
    scenario.save(tmp_path / "scenario.json")
    loaded = fsto.Scenario.load(tmp_path / "scenario.json")
    assert loaded == scenario and '"yaml"' not in (tmp_path / "scenario.json").read_text()
    from_file = replace(scenario, static=StaticGeometry((), (OccupancyMap.load(tmp_path / "map.yaml"),)))
    from_file.save(tmp_path / "referring.json")
    assert '"yaml": "map.yaml"' in (tmp_path / "referring.json").read_text()
    first, second = Planner().plan(scenario), Planner().plan(fsto.Scenario.load(tmp_path / "referring.json"))
    assert first.success and second.success and first.stage2 is not None and second.stage2 is not None
    assert first.stage2.cost == second.stage2.cost
