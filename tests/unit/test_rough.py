"""Stage 1 on scenarios: the grid aligned with the covering circle, the wait at the start, the
exact start check, the hold through an obstacle at the start, and the continuous-time safety of
the rough path."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from brute_force import centre_clearance
from fsto import ConstantVelocity, MoveSet, Obstacle, SearchSettings, SearchStatus, StartBlockedError, State, Waypoints
from fsto.model import Scenario
from fsto.rough import grid_of, rough_plan, searched_point, start_hold_layers, start_wait_layers, toward_goal_moves
from fsto.scenarios import paper_example, table2_case
from regressions import REGRESSIONS


def path_clearance(scenario: Scenario, t: np.ndarray, x: np.ndarray, y: np.ndarray, step: float = 1e-3) -> float:
    """Brute force: the covering circle centred on the rough path, linear between layers."""
    times = np.arange(0.0, scenario.horizon + step / 2, step)
    return centre_clearance(scenario, times, np.interp(times, t, x), np.interp(times, t, y))


def test_grid_puts_a_node_on_the_start_centre() -> None:
    scenario = paper_example()
    grid = grid_of(scenario, SearchSettings())
    x0, y0 = searched_point(scenario, SearchSettings(), scenario.start)
    assert (x0, y0) == pytest.approx((0.707, 5.0))
    assert np.isclose(grid.xs(), x0).any() and np.isclose(grid.ys(), y0).any()
    assert grid.dx == pytest.approx(1.0) and grid.x_min >= 0.0 and grid.x_max <= 40.0
    rear = grid_of(scenario, SearchSettings(node_point="rear_axle"))
    assert (rear.x_min, rear.x_max, rear.nx) == (0.0, 40.0, 41)


def test_wait_follows_the_start_speed() -> None:
    scenario = paper_example()
    assert start_wait_layers(scenario, SearchSettings()) == 1
    moving = replace(scenario, start=State(0.0, 5.0, v=1.0))
    assert start_wait_layers(moving, SearchSettings()) == 0
    assert start_wait_layers(scenario, SearchSettings(start_wait=3)) == 3
    plan = rough_plan(scenario)
    assert plan.result.found and plan.point == "centre"
    assert (plan.result.x[0], plan.result.x[1]) == pytest.approx((0.707, 0.707)), "waits one layer, then moves"


def test_an_obstacle_parked_beside_the_start_does_not_block_it() -> None:
    # 0.2 m of clearance at rest: the swept grid alone would call the start node occupied.
    beside = Obstacle(0.5, ConstantVelocity((0.707, 5.0 - 2.7)))
    scenario = replace(paper_example(), obstacles=(beside,))
    plan = rough_plan(scenario)
    assert plan.result.found
    assert path_clearance(scenario, plan.result.t, plan.result.x, plan.result.y) >= 0.0


def test_an_obstacle_running_over_the_waiting_vehicle_blocks_the_start() -> None:
    crossing = Obstacle(0.5, Waypoints(np.array([0.0, 2.0]), np.array([0.707, 0.707]), np.array([0.0, 10.0])))
    scenario = replace(paper_example(), obstacles=(crossing,))
    with pytest.raises(StartBlockedError, match="waiting at the start"):
        rough_plan(scenario)
    # Moving off at once (the paper's rule) does not escape either: the first moves are allowed,
    # the nodes they reach are swept by the obstacle.
    hasty = rough_plan(scenario, SearchSettings(start_wait=0)).result
    assert hasty.status == SearchStatus.NO_PATH and hasty.deepest_layer == 0
    # Holding through it: the obstacle has passed by t = 2 s. A hold from layer 1, which the
    # obstacle still covers, leaves from the first layer it does not.
    assert start_hold_layers(scenario, SearchSettings()) == 2
    for hold in (1, 2):
        held = rough_plan(scenario, SearchSettings(start_wait=hold, check_wait=False)).result
        assert held.found and held.x[:4] == pytest.approx([0.707, 0.707, 0.707, 1.707])


def test_a_hold_at_the_start_ends_once_the_vehicle_can_leave() -> None:
    parked = Obstacle(0.5, ConstantVelocity((0.707, 5.0)))
    scenario = replace(paper_example(), obstacles=(parked,))
    assert start_hold_layers(scenario, SearchSettings()) == 0, "an obstacle that never leaves is not held through"
    with pytest.raises(StartBlockedError, match=r"holding at the start from t = 3 s to 13 s"):
        rough_plan(scenario, SearchSettings(start_wait=3, check_wait=False))
    # An hour's horizon: the hit test thins its samples, and a hold of 3002 layers checks no wait.
    late = Waypoints(np.array([0.0, 3000.0, 3002.0, 3600.0]), np.full(4, 0.707), np.array([-50.0, 0.0, 10.0, 60.0]))
    hour = replace(paper_example(), horizon=3600.0, obstacles=(Obstacle(0.5, late),))
    assert start_hold_layers(hour, SearchSettings()) == 3002
    held = rough_plan(hour, SearchSettings(start_wait=3002, check_wait=False)).result
    assert held.found and held.t[np.argmax(held.x != held.x[0])] >= 3003.0


def test_a_longer_wait_lets_an_obstacle_beside_the_start_pass() -> None:
    # The obstacle starts 0.4 m from touching, just ahead, and every node a first move reaches is
    # swept by it; waiting at the start until it has gone on is clear.
    scenario = REGRESSIONS["longer_first_wait"].scenario()
    assert not rough_plan(scenario, SearchSettings(max_extra_wait=0.0)).result.found
    result = rough_plan(scenario).result
    assert result.found
    waited = int(np.argmax(np.hypot(np.diff(result.x), np.diff(result.y)) > 0))
    assert waited > start_wait_layers(scenario, SearchSettings())
    assert path_clearance(scenario, result.t, result.x, result.y) >= 0.0


@pytest.mark.parametrize("n_obstacles", [3, 10])
def test_rough_paths_are_clear_in_continuous_time(n_obstacles: int) -> None:
    found = 0
    for seed in range(25):
        scenario = table2_case(n_obstacles, seed)
        try:
            plan = rough_plan(scenario)
        except StartBlockedError:
            continue
        if plan.result.found:
            found += 1
            assert path_clearance(scenario, plan.result.t, plan.result.x, plan.result.y) >= -1e-9, seed
    assert found >= 22


@given(angle=st.floats(-math.pi, math.pi), length=st.floats(1e-3, 1e3))
def test_toward_goal_moves_are_the_paper_moves_turned_to_the_nearest_grid_direction(angle: float, length: float) -> None:
    dx, dy = length * math.cos(angle), length * math.sin(angle)
    steps = toward_goal_moves(dx, dy).steps
    assert len(steps) == 4 and steps[-1] == (0, 0)
    ahead = steps[2]
    # Straight on is the grid direction at the least angle from (dx, dy): within 22.5 degrees.
    turn = math.remainder(math.atan2(ahead[1], ahead[0]) - angle, math.tau)
    assert abs(turn) <= math.pi / 8 + 1e-9
    # The other two lie 45 degrees either side of it, and the order is the paper's.
    for side, sign in ((steps[0], -1), (steps[1], 1)):
        assert math.remainder(math.atan2(side[1], side[0]) - math.atan2(ahead[1], ahead[0]), math.tau) == pytest.approx(sign * math.pi / 4)
    assert max(abs(c) for step in steps for c in step) == 1


def test_toward_goal_moves_along_x_are_the_paper_moves_and_search_plans_any_direction() -> None:
    assert toward_goal_moves(40.0, 0.0).steps == MoveSet.forward().steps == toward_goal_moves(0.0, 0.0).steps
    # On the Table II family the two searches are one and the same.
    scenario = table2_case(6, seed=3)
    forward = rough_plan(scenario, SearchSettings(moves="forward")).result
    turned = rough_plan(scenario, SearchSettings(moves="toward_goal")).result
    assert np.array_equal(forward.nodes, turned.nodes) and forward.cost == turned.cost
    # A goal behind the vehicle, to the lower left: the forward moves can only wait, the turned ones get there.
    behind = replace(scenario, start=State(30.0, 8.0), goal=State(5.0, 2.0), obstacles=())
    settings = SearchSettings(moves="toward_goal")
    path = rough_plan(behind, settings).result
    goal = searched_point(behind, settings, behind.goal)
    assert path.found and math.hypot(path.x[-1] - goal[0], path.y[-1] - goal[1]) <= 1.5
    stuck = rough_plan(behind, SearchSettings(moves="forward")).result
    assert stuck.x.min() >= searched_point(behind, settings, behind.start)[0] - 1e-9
