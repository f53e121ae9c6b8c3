"""The planner's list of attempts (``fsto.planner.strategy``)."""

from __future__ import annotations

from fsto import PlannerSettings
from fsto.planner.strategy import Attempt, Rough, When


def searched_moves(attempts: tuple[Attempt, ...]) -> list[tuple[str, str]]:
    """Each searching attempt's label and the move set of its first search."""
    return [(attempt.label, attempt.searches[0].moves) for attempt in attempts if attempt.searches]


def test_a_scene_with_static_geometry_searches_with_the_static_moves_and_retries_the_usual_ones() -> None:
    settings = PlannerSettings()
    open_scene, walls = searched_moves(settings.strategy(static=False)), searched_moves(settings.strategy(static=True))
    assert open_scene[0] == ("search", "toward_goal") and ("moves omni", "omni") in open_scene
    assert walls[0] == ("search", "omni") and ("moves toward_goal", "toward_goal") in walls
    assert "moves omni" not in dict(walls)

    # The waits and the other retries search with the scene's moves, in the same order.
    def others(attempts: list[tuple[str, str]]) -> list[str]:
        return [label for label, _ in attempts if not label.startswith("moves")]

    assert others(open_scene) == others(walls)
    assert {moves for label, moves in walls if label.startswith("wait")} == {"omni"}
    # Without static moves, and for the paper's pipeline, the scene changes nothing.
    for same in (PlannerSettings(static_moves=None), PlannerSettings.paper()):
        assert same.strategy(static=True) == same.strategy(static=False)


def test_the_straight_line_is_the_last_attempt_and_runs_only_while_no_search_found_a_path() -> None:
    for static in (False, True):
        attempts = PlannerSettings().strategy(static=static)
        assert [a.label for a in attempts].count("straight line") == 1
        last = attempts[-1]
        assert (last.label, last.when, last.rough, last.searches) == ("straight line", When.SEARCH_FAILED, Rough.STRAIGHT, ())
        assert "straight line" not in [a.label for a in PlannerSettings(retry_straight=False).strategy(static=static)]
    assert "straight line" not in [a.label for a in PlannerSettings.paper().strategy()]
