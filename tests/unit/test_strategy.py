"""The planner's list of attempts (``fsto.planner.strategy``)."""

from __future__ import annotations

from dataclasses import replace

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
        return [label for label, _ in attempts if not label.startswith("moves") and label != "fallback solvers"]

    assert others(open_scene) == others(walls)
    assert {moves for label, moves in walls if label.startswith("wait")} == {"omni"}
    # Without static moves, and for the paper's pipeline, the scene changes nothing but the
    # fallback solvers' attempt (the paper's pipeline has none).
    for same in (PlannerSettings(static_moves=None), PlannerSettings.paper()):
        open_attempts = tuple(attempt for attempt in same.strategy(static=False) if attempt.label != "fallback solvers")
        assert same.strategy(static=True) == open_attempts
    assert PlannerSettings.paper().strategy(static=False) == PlannerSettings.paper().strategy(static=True)


def test_the_straight_line_is_the_last_attempt_and_runs_only_while_no_search_found_a_path() -> None:
    for static in (False, True):
        attempts = PlannerSettings().strategy(static=static)
        assert [a.label for a in attempts].count("straight line") == 1
        last = attempts[-1]
        assert (last.label, last.when, last.rough, last.searches) == ("straight line", When.SEARCH_FAILED, Rough.STRAIGHT, ())
        assert "straight line" not in [a.label for a in PlannerSettings(retry_straight=False).strategy(static=static)]
    assert "straight line" not in [a.label for a in PlannerSettings.paper().strategy()]


def test_the_fallback_solvers_have_one_attempt_of_their_own_after_the_retries_on_open_scenes_only() -> None:
    settings = PlannerSettings()
    fallbacks = tuple(solve.solver for solve in settings.ocp.attempts() if solve.solver != "riccati")
    assert fallbacks == ("fatrop", "ipopt")
    open_scene, walls = settings.strategy(static=False), settings.strategy(static=True)
    labels = [attempt.label for attempt in open_scene]
    assert labels[-2:] == ["fallback solvers", "straight line"] and labels.index("hold") < labels.index("fallback solvers")
    own = open_scene[labels.index("fallback solvers")]
    assert own.when is When.STAGE2_UNCONVERGED and own.searches == open_scene[0].searches
    assert tuple(solve.solver for solve in own.solves) == fallbacks
    # Every search attempt but that one runs the Riccati solver and its restart alone; the
    # straight line, the last resort, the whole chain.
    for attempt in (*open_scene, *walls):
        solvers = {solve.solver for solve in attempt.solves}
        if attempt.label == "straight line":
            assert solvers == {"riccati", *fallbacks}
        elif attempt is not own:
            assert solvers == {"riccati"}, attempt.label
    assert "fallback solvers" not in [attempt.label for attempt in walls]
    # Without fallbacks there is no such attempt.
    bare = PlannerSettings(ocp=replace(settings.ocp, fallback=()))
    assert "fallback solvers" not in [attempt.label for attempt in bare.strategy(static=False)]


def test_on_coarse_elements_the_finer_elements_are_the_first_retry_and_the_rest_keeps_its_order() -> None:
    settings = PlannerSettings()
    fine = [attempt.label for attempt in settings.strategy()]
    coarse = [attempt.label for attempt in settings.strategy(coarse=True)]
    assert fine.index("160 elements") > fine.index("moves omni") > fine.index("wait 2 s") > fine.index("search") == 0
    assert coarse[:3] == ["search", "160 elements", "wait 2 s"]
    assert [label for label in coarse if label != "160 elements"] == [label for label in fine if label != "160 elements"]
    # The attempt itself is the same, only earlier; without element retries there is nothing to move.
    assert settings.strategy(coarse=True)[1] == settings.strategy()[fine.index("160 elements")]
    bare = PlannerSettings(retry_elements=())
    assert bare.strategy(coarse=True) == bare.strategy()
