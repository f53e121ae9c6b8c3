"""Paths through a swept occupancy keep clearance >= 0 from every obstacle at every instant."""

import numpy as np
from hypothesis import given

import fsto
from stage1_cases import Case, cases

SAMPLES_PER_STEP = 200


def clearance_along(case: Case, result: fsto.SearchResult) -> float:
    """Minimum over dense times of |ego - obstacle| - (R_ego + offset + r), the ego moving
    linearly between path nodes and the obstacles linearly between their samples."""
    t = np.concatenate([np.linspace(a, b, SAMPLES_PER_STEP, endpoint=False) for a, b in zip(result.t, result.t[1:])])
    t = np.sort(np.concatenate([t, result.t, [s for s in case.times if 0 <= s <= result.t[-1]]]))
    ego_x, ego_y = np.interp(t, result.t, result.x), np.interp(t, result.t, result.y)
    worst = np.inf
    for xs, ys, r in zip(case.obstacle_x, case.obstacle_y, case.radii):
        gap = np.hypot(ego_x - np.interp(t, case.times, xs), ego_y - np.interp(t, case.times, ys))
        worst = min(worst, float((gap - (case.ego_radius + case.ego_offset + r)).min()))
    return worst


@given(cases(modes=("swept",)))
def test_swept_paths_are_collision_free_in_continuous_time(case: Case) -> None:
    occupancy = case.rasterize()
    i0, j0 = case.start_node
    if occupancy.is_occupied(i0, j0, 0):
        return
    result = fsto.search(occupancy, case.move_set(), case.start(), case.goal, goal_weight=case.goal_weight)
    if result.found:
        assert clearance_along(case, result) >= 0.0


def test_point_mode_can_clip_an_obstacle_between_layers() -> None:
    # A fast obstacle crosses y = 0.5 between layers 0 and 1: the point test misses it.
    case = Case(
        bounds=(0.0, 4.0, 0.0, 1.0, 2.0),
        resolution=(1.0, 1.0, 1.0),
        times=[0.0, 2.0],
        obstacle_x=[[-4.0, 8.0]],
        obstacle_y=[[0.0, 0.0]],
        radii=[0.3],
        ego_radius=0.2,
        ego_offset=0.0,
        moves="forward",
        mode="point",
        start_node=(0, 0),
        goal=(4.0, 0.0),
        goal_weight=10.0,
    )
    result = fsto.search(case.rasterize(), case.move_set(), case.start(), case.goal)
    assert result.found
    assert clearance_along(case, result) < 0.0
    swept = Case(**{**case.__dict__, "mode": "swept"})
    occupancy = swept.rasterize()
    assert occupancy.is_occupied(0, 0, 0), "the sweep sees the obstacle reach the start"
