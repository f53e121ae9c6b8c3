"""The Rust Stage 1 agrees with the pure-Python reference on random cases."""

import math

import numpy as np
import pytest
from hypothesis import given

import fsto
import reference
from stage1_cases import MOVE_SETS, Case, cases


def reference_occupancy(case: Case) -> np.ndarray:
    grid = case.ref_grid()
    reach = max(math.hypot(di * grid.x.step, dj * grid.y.step) for di, dj in MOVE_SETS[case.moves])
    return reference.rasterize(
        grid, case.times, case.obstacle_x, case.obstacle_y, case.radii, case.ego_radius, case.ego_offset, reach, case.mode
    )


@given(cases())
def test_occupancy_matches_reference(case: Case) -> None:
    occupancy = case.rasterize()
    expected = reference_occupancy(case)
    actual = occupancy.to_numpy()
    assert actual.shape == expected.shape
    mismatch = np.argwhere(actual != expected)
    assert mismatch.size == 0, f"{len(mismatch)} nodes differ, first (k, j, i) = {mismatch[0].tolist()}"
    assert occupancy.count_occupied() == int(expected.sum())


def search_outcome(case: Case, occupancy: fsto.Occupancy) -> tuple[object, ...]:
    try:
        result = fsto.search(
            occupancy, case.move_set(), case.start(), case.goal, goal_weight=case.goal_weight, start_layer=case.start_layer
        )
    except fsto.StartBlockedError as err:
        return ("blocked", str(err))
    return (result.status, result.cost, result.nodes.tolist(), result.deepest_layer)


@given(cases())
def test_occupancy_reachable_from_the_start_searches_as_the_whole_one(case: Case) -> None:
    whole = case.rasterize()
    reachable = case.rasterize(reachable_from=case.start())
    assert reachable.reachable_from == case.start() and whole.reachable_from is None
    occupied, within = whole.to_numpy(), reachable.to_numpy()
    assert (within >= occupied).all(), "nodes outside the cone read as occupied, those inside as before"
    assert search_outcome(case, reachable) == search_outcome(case, whole)


@given(cases())
def test_search_cost_matches_reference(case: Case) -> None:
    occupancy = case.rasterize()
    i0, j0 = case.start_node
    k0 = case.start_layer
    if occupancy.is_occupied(i0, j0, k0):
        with pytest.raises(fsto.StartBlockedError, match="occupied"):
            fsto.search(occupancy, case.move_set(), case.start(), case.goal, goal_weight=case.goal_weight, start_layer=k0)
        return
    result = fsto.search(occupancy, case.move_set(), case.start(), case.goal, goal_weight=case.goal_weight, start_layer=k0)
    occupied = occupancy.to_numpy()
    for informed in (True, False):
        expected = reference.search(
            case.ref_grid(), occupied, MOVE_SETS[case.moves], case.start(), case.goal, case.goal_weight, informed, k0
        )
        assert result.found == expected.found
        if expected.found:
            assert result.cost == pytest.approx(expected.cost, rel=1e-9, abs=1e-9)
        else:
            assert result.status == fsto.SearchStatus.NO_PATH
            assert result.deepest_layer == expected.deepest_layer
    if result.found:
        nodes = result.nodes
        assert nodes[:, 2].tolist() == list(range(occupied.shape[0])), "one node per layer, time increasing"
        assert (nodes[: k0 + 1, :2] == [i0, j0]).all(), "the path waits at the start until the start layer"
        assert not occupied[nodes[k0:, 2], nodes[k0:, 1], nodes[k0:, 0]].any(), "the path only uses free nodes from there"
        steps = {tuple(step) for step in np.diff(nodes[:, :2], axis=0).tolist()}
        assert steps <= set(MOVE_SETS[case.moves]), "the path only uses allowed moves"
        grid = case.grid()
        length = np.hypot(np.diff(result.x), np.diff(result.y)).sum()
        terminal = math.hypot(result.x[-1] - case.goal[0], result.y[-1] - case.goal[1])
        assert result.cost == pytest.approx(length + case.goal_weight * terminal, rel=1e-9, abs=1e-9)
        assert result.t[-1] == pytest.approx(grid.horizon)
