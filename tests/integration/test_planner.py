"""The planner end to end: Stage 1, the warm start, Stage 2 and the verifier on seeded scenarios."""

from __future__ import annotations

import itertools
import json
import math
import threading
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fsto
from brute_force import trajectory_clearance
from fsto import (
    ConstantVelocity,
    Obstacle,
    OcpSettings,
    Planner,
    PlannerSettings,
    PlanningFailedError,
    PlanResult,
    PlanStatus,
    SearchSettings,
    Stage2Status,
    StartBlockedError,
    Vehicle,
    plan,
    verify,
)
from fsto.cli import describe
from fsto.guess import guess_from_path, straight_line_guess
from fsto.model import FloatArray, Scenario
from fsto.ocp import (
    ROOT_SMOOTHING,
    Guess,
    ProblemShape,
    TrajectoryProblem,
    collision_row,
    node_gaps,
    node_times,
    obstacle_gaps,
    required_distances,
)
from fsto.rough import rough_plan, start_hold_layers
from fsto.scenarios import big_scene_case, paper_example, table2_case, warehouse_fleet
from regressions import REGRESSIONS, planned

FSTO = Planner()


def winding(scenario: Scenario, t: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """Total angle each obstacle's offset to the ego turns through: equal up to pi, same side."""
    times = np.linspace(0.0, scenario.horizon, 801)
    px, py = np.interp(times, t, x), np.interp(times, t, y)
    offsets = scenario.obstacle_positions(times)
    angles = np.unwrap(np.arctan2(py - offsets[..., 1], px - offsets[..., 0]), axis=1)
    total: FloatArray = angles[:, -1] - angles[:, 0]
    return total


def test_paper_example_plans_verified_and_homotopic_to_the_rough_path() -> None:
    scenario = paper_example(seed=0)
    result = FSTO.plan(scenario)
    assert result.status is PlanStatus.SUCCESS, result.summary()
    assert result.stage1.status == "found" and result.stage2.status == "converged"
    trajectory, path = result.trajectory, result.stage1.path
    assert trajectory is not None and path is not None
    assert len(trajectory.t) == 81 and trajectory.t[-1] == 40.0
    again = verify(scenario, trajectory.t, trajectory.states, trajectory.controls)
    assert again.passed and again.certified_clearance is not None and again.certified_clearance >= 0.0
    assert trajectory_clearance(scenario, trajectory, step=1e-3) >= 0.0
    assert path.point == "centre"
    gx, gy = trajectory.centre(scenario.vehicle.centre_offset)
    np.testing.assert_allclose(winding(scenario, path.t, path.x, path.y), winding(scenario, trajectory.t, gx, gy), atol=np.pi / 2)
    # It gets closer to the goal than where the rough path stopped, or no farther.
    goal_centre = 40.0 + scenario.vehicle.centre_offset
    assert np.hypot(gx[-1] - goal_centre, gy[-1] - 5.0) <= np.hypot(path.x[-1] - goal_centre, path.y[-1] - 5.0) + 1e-6


@pytest.mark.parametrize("n_obstacles", [1, 4, 7, 10])
def test_every_success_passes_an_independent_dense_check(n_obstacles: int) -> None:
    outcomes = []
    for seed in range(12):
        scenario = table2_case(n_obstacles, seed)
        result = FSTO.plan(scenario)
        outcomes.append(result.status)
        if result.success:
            trajectory = result.trajectory
            assert trajectory is not None
            assert trajectory_clearance(scenario, trajectory, step=2e-3) >= 0.0
            report = verify(scenario, trajectory.t, trajectory.states, trajectory.controls)
            assert report.passed, report
            assert abs(trajectory.v[-1]) < 1e-6 and trajectory.a[-1] == 0.0
    assert outcomes.count(PlanStatus.SUCCESS) >= 7, outcomes


def test_paper_formulation_is_reported_when_it_cuts_corners() -> None:
    # The paper's explicit-Euler nodes are not the motion of their controls, and its node-only
    # constraints (2) let the optimum graze obstacles between nodes: the verifier rejects those,
    # and the status says so instead of success.
    paper = Planner(PlannerSettings.paper())
    plans = [paper.plan(table2_case(10, seed)) for seed in range(36, 40)]
    assert all(plan.status is PlanStatus.VERIFICATION_FAILED for plan in plans)
    failures = [set(plan.verification.failures) for plan in plans if plan.verification is not None]
    assert len(failures) == 4 and all({"dynamics", "drift"} <= found for found in failures)
    assert any("collision" in found for found in failures)
    with pytest.raises(PlanningFailedError, match="verifier rejects: dynamics, drift") as raised:
        plans[-1].raise_for_status()
    assert raised.value.status == "verification_failed" and raised.value.result is plans[-1]
    assert table2_case(10, 39) == REGRESSIONS["paper_cuts_corners"].scenario() and planned("paper_cuts_corners").success


def test_distance_rows_are_the_squared_rows_in_fewer_iterations() -> None:
    # The same constraint set in two forms: from the same warm start both reach the same optimum.
    plans = {
        form: Planner(PlannerSettings(ocp=OcpSettings(solver="fatrop", collision_rows=form))).plan(table2_case(10, 2))
        for form in ("distance", "squared")
    }
    distance, squared = plans["distance"], plans["squared"]
    assert distance.success and squared.success
    assert distance.stage2.cost == pytest.approx(squared.stage2.cost, rel=1e-6)
    assert distance.verification is not None and squared.verification is not None
    assert distance.verification.min_clearance == pytest.approx(squared.verification.min_clearance, abs=1e-5)
    assert PlannerSettings.paper().ocp.collision_rows == "squared"
    with pytest.raises(ValueError, match="collision_rows"):
        OcpSettings(collision_rows="cubed")  # type: ignore[arg-type]


@given(st.floats(0.0, 1e4), st.floats(0.01, 50.0))
def test_distance_rows_keep_the_sign_of_the_squared_rows(squared_gap: float, distance: float) -> None:
    # Both sides carry the smoothing, so the distance row is a monotone image of the squared one:
    # it never lets a centre closer than the squared row would, nor forbids one it would allow.
    squared = collision_row(squared_gap, distance, "squared")
    rooted = collision_row(squared_gap, distance, "distance")
    assert (squared > 0) <= (rooted >= 0) and (squared < 0) <= (rooted <= 0)
    # And it measures metres: the clearance, up to the smoothing's square root.
    assert abs(rooted - (math.sqrt(squared_gap) - distance)) <= math.sqrt(ROOT_SMOOTHING)


def test_search_failure_is_a_status() -> None:
    scenario = paper_example()
    blocked = replace(scenario, obstacles=(Obstacle(1.0, ConstantVelocity((2.0, 5.0))),))
    result = FSTO.plan(blocked)
    assert result.status is PlanStatus.SEARCH_FAILED and result.stage1.status == "start_blocked"
    assert result.trajectory is None and result.stage2.status == "skipped"
    with pytest.raises(PlanningFailedError):
        result.raise_for_status()


def test_straight_line_competitor_skips_the_search() -> None:
    result = Planner(PlannerSettings(init="straight")).plan(table2_case(1, 3))
    assert result.stage1.status == "skipped" and result.stage1.path is None
    assert result.stage2.init == "straight" and result.stage2.iterations > 0


def test_result_round_trips_through_json() -> None:
    for result in (
        FSTO.plan(paper_example()),
        FSTO.plan(replace(paper_example(), obstacles=(Obstacle(1.0, ConstantVelocity((2.0, 5.0))),))),
    ):
        text = result.to_json()
        data = json.loads(text)
        assert data["format"] == "fsto.result/2" and data["status"] == result.status.value
        assert set(data) >= {"success", "stage1", "stage2", "trajectory", "verification"}
        back = PlanResult.from_json(text)
        assert back == result
    assert set(data["stage2"]) >= {"status", "time_s", "iterations", "cost", "solver"}
    with pytest.raises(ValueError, match=r"fsto\.result/1"):
        PlanResult.from_dict({"format": "something else"})


def test_the_result_says_where_the_plan_ends_against_the_goal_and_the_tolerance_judges_it() -> None:
    scenario = table2_case(4, seed=3)
    relaxed = FSTO.plan(scenario)
    assert relaxed.success and relaxed.goal is not None and relaxed.reached_goal is None
    end, goal, offset = relaxed.trajectory.states[-1], scenario.goal, scenario.vehicle.centre_offset  # type: ignore[union-attr]
    assert relaxed.goal.distance == pytest.approx(math.hypot(end[0] - goal.x, end[1] - goal.y), abs=1e-12)
    centre = end[:2] + offset * np.array([math.cos(end[2]), math.sin(end[2])])
    assert relaxed.goal.centre_distance == pytest.approx(math.hypot(centre[0] - goal.x - offset, centre[1] - goal.y), abs=1e-12)
    assert relaxed.goal.speed == pytest.approx(end[3]) and abs(relaxed.goal.heading_error) <= math.pi
    short, generous = relaxed.goal.distance / 2, relaxed.goal.distance * 2
    strict = Planner(PlannerSettings(goal_tolerance=short)).plan(scenario)
    # The same verified motion, judged against the tolerance: drivable, yet not arrived.
    assert strict.status is PlanStatus.GOAL_NOT_REACHED and not strict.success and strict.verified and strict.reached_goal is False
    assert strict.verification is not None and strict.verification.passed and strict.trajectory == relaxed.trajectory
    assert json.loads(strict.to_json())["goal"]["reached"] is False and PlanResult.from_json(strict.to_json()) == strict
    with pytest.raises(fsto.PlanningFailedError, match="goal_not_reached"):
        strict.raise_for_status()
    assert Planner(PlannerSettings(goal_tolerance=generous)).plan(scenario).reached_goal is True
    # A plan that fails keeps its own status whatever the tolerance.
    blocked = replace(scenario, obstacles=(Obstacle(3.0, ConstantVelocity((1.0, 5.0))),))
    assert Planner(PlannerSettings(goal_tolerance=0.0)).plan(blocked).status is not PlanStatus.GOAL_NOT_REACHED
    for bad in (-1.0, math.nan, "1"):
        with pytest.raises(fsto.InvalidInputError, match=r"PlannerSettings\.goal_tolerance: must be None or metres"):
            PlannerSettings(goal_tolerance=bad)  # type: ignore[arg-type]


def test_solvers_are_built_once_per_shape_and_both_solvers_work() -> None:
    planner = Planner(PlannerSettings(ocp=OcpSettings(solver="ipopt")))
    first, second = table2_case(3, 1), table2_case(3, 2)
    assert planner.plan(first).success and planner.plan(second).success
    shape = ProblemShape.of(first, planner.settings.ocp)
    assert shape == ProblemShape.of(second, planner.settings.ocp) and planner.solver_count(shape) == 1
    assert planner.plan(second).stage2.build_time_s == 0.0
    riccati = FSTO.plan(first)
    ipopt = planner.plan(first)
    assert riccati.stage2.solver == "riccati" and ipopt.stage2.solver == "ipopt"
    assert riccati.stage2.cost == pytest.approx(ipopt.stage2.cost, rel=1e-4, abs=1e-6)
    assert plan(first).to_dict()["trajectory"] == FSTO.plan(first).to_dict()["trajectory"]


@pytest.mark.parametrize(
    ("options", "vehicle"),
    [
        ({}, Vehicle()),
        ({}, Vehicle(discs=3)),
        ({"terminal_safety": 3.0}, Vehicle()),
        ({"keep_in_map": False}, Vehicle()),
        ({"elastic": False}, Vehicle()),
        ({"regularization": 0.1}, Vehicle()),
    ],
)
def test_the_riccati_solver_finds_fatrops_optimum(options: dict[str, object], vehicle: Vehicle) -> None:
    """The Rust interior-point solver imposes the same problem as the CasADi one: from the same
    rough path both end at the same local optimum, which the verifier accepts. (It stops at its
    first acceptable iterate: costs agree to 1e-3, not to fatrop's tolerance.)"""
    alone = {"retry_waits": (), "retry_moves": (), "retry_elements": (), "retry_hold": False}
    solvers = {
        name: Planner(PlannerSettings(ocp=OcpSettings(solver=name, fallback=(), **options), **alone)) for name in ("fatrop", "riccati")
    }  # type: ignore[arg-type]
    for seed in (1, 2, 7):
        scenario = table2_case(5, seed, vehicle=vehicle)
        fatrop, riccati = (solvers[name].plan(scenario) for name in ("fatrop", "riccati"))
        assert fatrop.success and riccati.success, (seed, fatrop.status, riccati.status)
        assert riccati.stage2.solver == "riccati" and riccati.stage2.return_status in ("converged", "acceptable")
        assert riccati.stage2.cost == pytest.approx(fatrop.stage2.cost, rel=1e-3, abs=1e-6)
        assert riccati.trajectory is not None and fatrop.trajectory is not None
        assert np.abs(riccati.trajectory.x - fatrop.trajectory.x).max() < 1e-2


def test_the_riccati_solver_rejects_squared_rows() -> None:
    with pytest.raises(ValueError, match="distance collision rows only"):
        OcpSettings(solver="riccati", collision_rows="squared")


def run_in_threads(plan_for_thread: list[Planner], cases: list[Scenario]) -> list[object]:
    """Plans case i on thread i % threads with that thread's planner; the trajectories in order."""
    found: dict[int, object] = {}
    failures: list[BaseException] = []

    def work(thread: int) -> None:
        try:
            for index in range(thread, len(cases), len(plan_for_thread)):
                found[index] = plan_for_thread[thread].plan(cases[index]).to_dict()["trajectory"]
        except BaseException as err:  # surfaced below: a thread's exception must fail the test
            failures.append(err)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(plan_for_thread))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    assert not failures and not any(t.is_alive() for t in threads)
    return [found[i] for i in range(len(cases))]


def test_eight_threads_sharing_or_owning_planners_match_sequential_results() -> None:
    cases = [table2_case(n, seed) for seed in range(4) for n in (2, 5, 8, 10)]
    sequential = Planner()
    expected = [sequential.plan(case).to_dict()["trajectory"] for case in cases]
    shared = Planner()
    assert run_in_threads([shared] * 8, cases) == expected
    assert run_in_threads([Planner() for _ in range(8)], cases) == expected
    # Solvers outlive the threads that borrowed them: at most one per concurrent plan of a shape.
    shapes = {ProblemShape.of(case, shared.settings.ocp) for case in cases}
    assert all(1 <= shared.solver_count(shape) <= 8 for shape in shapes)


@given(
    steps=st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), min_size=1, max_size=40),
    theta=st.floats(-3.0, 3.0),
)
def test_guess_respects_bounds_and_starts_at_the_start(steps: list[tuple[float, float]], theta: float) -> None:
    base = paper_example()
    # Two metres in, the body's centre stays in the map whatever the heading.
    scenario = replace(base, start=replace(base.start, x=2.0, theta=theta))
    start = scenario.start
    path = np.cumsum(np.vstack([[start.x, start.y], steps]), axis=0)
    path_t = np.linspace(0.0, scenario.horizon, len(path))
    times = node_times(scenario, 80)
    guess = guess_from_path(scenario, times, path_t, path[:, 0], path[:, 1])
    vehicle = scenario.vehicle
    assert guess.states.shape == (81, 5) and guess.controls.shape == (80, 2)
    np.testing.assert_array_equal(guess.states[0], [start.x, start.y, theta, 0.0, 0.0])
    assert (np.abs(guess.states[:, 3]) <= vehicle.v_max).all() and (np.abs(guess.states[:, 4]) <= vehicle.phi_max).all()
    assert (np.abs(guess.controls[:, 0]) <= vehicle.a_max).all() and (np.abs(guess.controls[:, 1]) <= vehicle.omega_max).all()
    # Headings follow the path without jumps of 2 pi.
    assert (np.abs(np.diff(guess.states[:, 2])) <= np.pi + 1e-12).all()


def test_an_unconverged_plan_is_reported_from_the_first_spacing_alone() -> None:
    # Three iterations leave the plan inside an obstacle: nlp_failed whatever the verifier says,
    # so its report skips the second look at five times the samples, which a plan that could
    # still pass gets.
    settings = PlannerSettings(
        ocp=OcpSettings(max_iterations=3, fallback=(), restart_barrier=None), retry_waits=(), retry_moves=(), retry_elements=()
    )
    scenario = table2_case(10, 0)
    result = Planner(replace(settings, retry_hold=False, retry_straight=False)).plan(scenario)
    assert result.status is PlanStatus.NLP_FAILED and result.verification is not None and result.trajectory is not None
    assert "collision" in result.verification.failures and result.verification.samples == 401
    trajectory = result.trajectory
    again = verify(scenario, trajectory.t, trajectory.states, trajectory.controls)
    assert "collision" in again.failures and again.samples == 2001
    assert again.certified_clearance is not None and result.verification.certified_clearance is not None
    assert result.verification.certified_clearance <= again.certified_clearance


def test_budgets_cut_plans_short_honestly() -> None:
    planner = Planner()
    # The Riccati solver, 6 caps of the fatrop fallback, the IPOPT one and the Riccati solver on
    # the retry's 160 elements
    assert planner.prepare([3]) == 9 and planner.prepare([3]) == 0
    scenario = table2_case(3, 1)
    unhurried = planner.plan(scenario, budget_s=30.0)
    reference = planner.plan(scenario)
    assert unhurried.success and unhurried.to_dict()["trajectory"] == reference.to_dict()["trajectory"]
    rushed = planner.plan(scenario, budget_s=1e-6)
    assert rushed.status is PlanStatus.DEADLINE and not rushed.success
    assert rushed.stage1.status in ("time_limit", "found") and rushed.stage2.status in ("skipped", "not_converged")
    with pytest.raises(PlanningFailedError, match="deadline"):
        rushed.raise_for_status()
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(fsto.InvalidInputError, match="budget_s"):
            planner.plan(scenario, budget_s=bad)


def test_a_budgeted_plan_builds_no_solver_and_oversized_problems_are_refused_up_front() -> None:
    # Two Riccati iterations do not converge: the plan needs the fatrop fallback, whose attempt
    # an unprepared planner under a budget does not build it for.
    settings = PlannerSettings(
        ocp=OcpSettings(max_iterations=2, restart_barrier=None, fallback=("fatrop",)), retry_waits=(), retry_moves=()
    )
    settings = replace(settings, retry_elements=(), retry_hold=False)
    unprepared = Planner(settings)
    rushed = unprepared.plan(paper_example(), budget_s=5.0)
    assert rushed.status is PlanStatus.DEADLINE and rushed.stage2.build_time_s == 0.0
    assert (rushed.stage2.solver, rushed.stage2.status, rushed.stage1.retries) == ("fatrop", Stage2Status.SKIPPED, 1)
    prepared = Planner(settings)
    prepared.prepare([len(paper_example().obstacles)])
    rescued = prepared.plan(paper_example(), budget_s=5.0)
    assert rescued.success and rescued.stage2.solver == "fatrop" and rescued.stage2.build_time_s == 0.0
    # 313 obstacles on 160 elements (the retry's) pass 50,000 rows: refused before any build.
    crowded = table2_case(313, 0)
    with pytest.raises(fsto.InvalidInputError, match=r"OcpSettings\.max_collision_rows: 313 obstacles x 1 discs x 160 elements"):
        Planner().plan(crowded)
    with pytest.raises(fsto.InvalidInputError, match="max_collision_rows"):
        Planner().prepare([313])
    with pytest.raises(fsto.InvalidInputError, match=r"scenario: must be an fsto\.Scenario, got None"):
        Planner().plan(None)  # type: ignore[arg-type]


def test_a_plan_that_fails_to_verify_retries_with_a_longer_start_wait() -> None:
    # From the 1 s wait Stage 2 converges with slack the verifier rejects (tests/data/regressions.json).
    scenario = REGRESSIONS["start_wait_retry"].scenario()
    once = Planner(PlannerSettings(retry_waits=(), retry_moves=(), retry_hold=False, retry_elements=())).plan(scenario)
    assert once.status is PlanStatus.VERIFICATION_FAILED and once.stage1.retries == 0
    result = planned("start_wait_retry")
    assert result.status is PlanStatus.SUCCESS and result.stage1.retries == 1, result.summary()
    path = result.stage1.path
    assert path is not None and path.t[np.argmax(path.x != path.x[0])] == 3.0  # waits 2 s, leaves at the third layer


def test_a_plan_the_waits_leave_unverified_retries_with_the_eight_neighbours() -> None:
    # With fatrop, from every forward rough path, whatever the start wait, Stage 2 converges with
    # slack left inside an obstacle; a rough path that steps sideways in place (move (0, 1)) leads
    # it to a verified trajectory.
    scenario, fatrop = REGRESSIONS["sideways_moves_retry"].scenario(), OcpSettings(solver="fatrop")
    forward = Planner(PlannerSettings(ocp=fatrop, retry_moves=(), retry_hold=False, retry_elements=())).plan(scenario)
    assert forward.status is PlanStatus.VERIFICATION_FAILED and forward.stage1.retries == 4, forward.summary()
    result = Planner(PlannerSettings(ocp=fatrop)).plan(scenario)
    assert result.status is PlanStatus.SUCCESS and result.stage1.retries == 5, result.summary()
    path = result.stage1.path
    assert path is not None
    steps = set(zip(np.diff(path.x).round(9).tolist(), np.diff(path.y).round(9).tolist()))
    assert steps - {(1.0, -1.0), (1.0, 1.0), (1.0, 0.0), (0.0, 0.0)}, f"only forward moves: {steps}"
    with pytest.raises(ValueError, match="retry_moves"):
        PlannerSettings(retry_moves=("sideways",))  # type: ignore[arg-type]


def test_a_plan_no_rough_path_verifies_retries_on_twice_the_elements() -> None:
    # On 80 elements every retry ends a millimetre inside an obstacle, on 160 the vehicle passes it.
    scenario = REGRESSIONS["elements_retry"].scenario()
    coarse = Planner(PlannerSettings(retry_hold=False, retry_elements=())).plan(scenario)
    assert coarse.status is PlanStatus.VERIFICATION_FAILED and coarse.stage1.retries == 5, coarse.summary()
    assert coarse.verification is not None and -0.01 < coarse.verification.min_clearance < 0.0
    result = planned("elements_retry")
    assert result.status is PlanStatus.SUCCESS and result.stage1.retries == 6, result.summary()
    assert result.stage2.elements == 160 and result.trajectory is not None and len(result.trajectory.t) == 161
    assert coarse.stage2.elements == 80
    # A budgeted plan has no deadline caps for 160 elements and stops at the other retries.
    assert Planner(PlannerSettings(retry_hold=False)).plan(scenario, budget_s=30.0).stage1.retries == 5
    for bad in ((1,), (80.0,)):
        with pytest.raises(ValueError, match="retry_elements"):
            PlannerSettings(retry_elements=bad)  # type: ignore[arg-type]


def test_a_plan_the_other_retries_leave_unverified_holds_at_the_start_through_the_obstacle() -> None:
    # An obstacle comes up from below onto the vehicle at rest from t = 2.6 s to 7.3 s. Every rough
    # path that leaves early leads Stage 2 into it, on 80 or 160 elements; the grid calls a longer
    # wait hit, yet the vehicle backing off by 0.7 m lets the obstacle pass.
    scenario = REGRESSIONS["hold_through_obstacle"].scenario()
    assert start_hold_layers(scenario, SearchSettings()) == 8
    with pytest.raises(StartBlockedError, match="waiting at the start"):
        rough_plan(scenario, SearchSettings(start_wait=8))
    others = Planner(PlannerSettings(retry_hold=False, retry_elements=())).plan(scenario)
    assert others.status is PlanStatus.VERIFICATION_FAILED and others.stage1.retries == 5, others.summary()
    result = planned("hold_through_obstacle")
    assert result.status is PlanStatus.SUCCESS and result.stage1.retries == 7 and result.stage2.elements == 80, result.summary()
    path, trajectory = result.stage1.path, result.trajectory
    assert path is not None and trajectory is not None
    assert np.all(path.x[path.t <= 8.0] == path.x[0]) and np.all(path.y[path.t <= 8.0] == path.y[0])
    assert trajectory.v.min() < -0.5 and trajectory.x.min() < -0.5, "backs off towards the map's edge"
    # Without an obstacle on the start there is nothing to hold through.
    assert start_hold_layers(table2_case(10, 5), SearchSettings()) == 0


def test_the_hold_follows_the_retries_whose_failure_it_needs() -> None:
    # The hold runs after a Stage 2 failure (or a blocked start). Here the first search finds no
    # path, so Stage 2 first fails at the moves retry, whose rough path runs into a mover; only a
    # hold after it verifies. With the hold first among the retries, the plan failed.
    result = Planner().plan(big_scene_case(200, 7))
    assert result.status is PlanStatus.SUCCESS and result.stage1.hold, result.summary()
    labels = [attempt.label for attempt in PlannerSettings().strategy()]
    assert labels.index("moves omni") < labels.index("hold")


def test_the_retries_order_depends_on_how_long_the_elements_are() -> None:
    # The big scene's 1.5 s elements: the first attempt fails verification, and the finer
    # elements, now the first retry, verify (after four waits and the moves retry, which all
    # failed, in the order of Table II's elements).
    coarse = Planner().plan(big_scene_case(10, 93))
    assert coarse.status is PlanStatus.SUCCESS and coarse.stage1.retries == 1 and coarse.stage2.elements == 160, coarse.summary()
    # Table II's 0.5 s elements: the waits come first, and the second verifies.
    fine = Planner().plan(table2_case(10, 145))
    assert fine.status is PlanStatus.SUCCESS and fine.stage1.retries == 2 and fine.stage2.elements == 80, fine.summary()


def test_a_start_stage1_calls_blocked_is_planned_from_a_hold_where_that_verifies() -> None:
    # An obstacle closes in on the start from t = 1 s, so Stage 1 finds no clear move out of it;
    # holding until it has passed at t = 6 s, Stage 2 lets it pass.
    scenario = REGRESSIONS["blocked_start_hold"].scenario()
    with pytest.raises(StartBlockedError, match="every move out of the start is hit"):
        rough_plan(scenario)
    assert start_hold_layers(scenario, SearchSettings()) == 6
    without = Planner(PlannerSettings(retry_hold=False, retry_straight=False)).plan(scenario)
    assert without.status is PlanStatus.SEARCH_FAILED and without.stage1.status == "start_blocked" and without.stage1.retries == 0
    result = planned("blocked_start_hold")
    assert result.status is PlanStatus.SUCCESS and result.stage1.retries == 1, result.summary()
    assert result.stage1.hold and not without.stage1.hold and PlanResult.from_json(result.to_json()).stage1.hold
    # No obstacle reaches the vehicle at rest after t = 1 s, but every move out of the start is hit
    # then; unchecked, the search leaves from a later layer.
    assert start_hold_layers(REGRESSIONS["blocked_moves_hold"].scenario(), SearchSettings()) == 1
    later = planned("blocked_moves_hold")
    assert later.status is PlanStatus.SUCCESS and later.stage1.hold and later.stage1.retries == 1, later.summary()
    # Neither the hold nor the straight line verifies, and the plan reports the blocked start.
    blocked = planned("blocked_start_reported")
    assert blocked.status is PlanStatus.SEARCH_FAILED and blocked.stage1.status == "start_blocked" and blocked.stage1.retries == 3


def test_a_plan_no_search_finds_a_path_for_tries_the_straight_line() -> None:
    # A vehicle at rest in an aisle, a mover coming down the aisle at it, there at t = 10 s: Stage
    # 1's occupancy leaves no way out in time with any move set, while Stage 2 from the straight
    # line drives it clear, and the verifier passes it.
    scenario = warehouse_fleet(10, 10, 0).scenario(1)
    without = Planner(PlannerSettings(retry_straight=False)).plan(scenario)
    assert without.status is PlanStatus.SEARCH_FAILED and without.stage1.status == "no_path"
    result = FSTO.plan(scenario)
    assert result.success and result.verification is not None and result.verification.passed, result.summary()
    assert (result.stage1.status, result.stage2.init) == ("no_path", "straight") and "from the straight line" in result.summary()
    assert "stage 1: no_path" in describe(scenario, result) and " from the straight line" in describe(scenario, result)
    assert result.trajectory is not None and trajectory_clearance(scenario, result.trajectory, step=2e-3) >= 0.0


def test_the_reported_cost_is_the_papers_without_the_elastic_penalty() -> None:
    # The first verifies with slack left within the margins of its collision rows, which the NLP's
    # objective prices at elastic_penalty per metre.
    for scenario in (REGRESSIONS["slack_within_margins"].scenario(), table2_case(5, 1)):
        result = FSTO.plan(scenario)
        assert result.success and result.trajectory is not None and result.stage2.cost is not None
        end, goal = result.trajectory, scenario.goal
        paper = (end.x[-1] - goal.x) ** 2 + (end.y[-1] - goal.y) ** 2 + (end.theta[-1] - goal.theta) ** 2
        assert result.stage2.cost == pytest.approx(paper, rel=1e-9, abs=1e-9)


def test_a_swept_search_without_a_path_falls_back_to_the_point_test() -> None:
    # The conservative swept occupancy closes every gap, the paper's point test leaves one, and
    # Stage 2 turns that rough path into a verified trajectory.
    scenario = REGRESSIONS["point_fallback"].scenario()
    strict = Planner(PlannerSettings(search=SearchSettings(point_fallback=False))).plan(scenario)
    assert strict.status is PlanStatus.SEARCH_FAILED and strict.stage1.status == "no_path"
    result = planned("point_fallback")
    assert result.status is PlanStatus.SUCCESS and result.verification is not None and result.verification.passed
    assert (result.stage1.status, result.stage1.mode) == ("found", "point")
    assert PlanResult.from_dict(result.to_dict()).stage1.mode == "point"


def test_prepare_solves_once_with_each_solver_a_plan_without_budget_uses(monkeypatch: pytest.MonkeyPatch) -> None:
    solved: list[str] = []
    original = TrajectoryProblem.solve

    def counted(self: TrajectoryProblem, *args: object, **kwargs: object) -> object:
        solved.append(self.shape.solver)
        return original(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(TrajectoryProblem, "solve", counted)
    planner = Planner()
    # The Riccati solver, six caps of the fatrop fallback, the IPOPT one and the Riccati solver on
    # 160 elements are built; the uncapped ones solve once, so their first-solve allocations
    # happen here and not in a plan.
    assert planner.prepare([2]) == 9 and sorted(solved) == ["fatrop", "ipopt", "riccati", "riccati"]
    assert planner.prepare([2]) == 0 and len(solved) == 4


@pytest.mark.parametrize("margin, elastic", [(5.0, False), (0.5, True)])
def test_a_screened_solve_solves_the_whole_problem(margin: float, elastic: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    # 30 obstacles on the big scene: the Riccati solver keeps the rows of those near the warm
    # start; with a small margin it keeps few at first and must take in, round by round, every
    # obstacle its solution comes near. With hard rows (no elastic slack, which may relax a row
    # within the margins the verifier does not need) every obstacle's rows hold.
    kept: list[int] = []
    pairs: list[float] = []
    once = TrajectoryProblem._riccati_once

    def counted(self: TrajectoryProblem, scenario: Scenario, settings: OcpSettings, *rest: object) -> object:
        kept.append(len(rest[3]))  # type: ignore[arg-type]
        node_rows = rest[-1]
        pairs.append(1.0 if node_rows is None else float(np.mean(node_rows)))  # type: ignore[arg-type]
        return once(self, scenario, settings, *rest)  # type: ignore[arg-type]

    monkeypatch.setattr(TrajectoryProblem, "_riccati_once", counted)
    ocp = replace(OcpSettings(), screen_margin=margin, elastic=elastic)
    screened, whole = Planner(PlannerSettings(ocp=ocp)), Planner(PlannerSettings(ocp=replace(ocp, screen_from=None)))
    for seed in range(3):
        scenario = big_scene_case(30, seed)
        result = screened.plan(scenario)
        assert result.success and result.trajectory is not None, result.summary()
        assert whole.plan(scenario).success
        if elastic:
            continue
        times = node_times(scenario, result.stage2.elements)
        distances = required_distances(scenario, times, ocp)
        positions = scenario.obstacle_positions(times)
        for j, offset in enumerate(scenario.vehicle.footprint()[0]):
            states = result.trajectory.states
            cx, cy = states[:, 0] + offset * np.cos(states[:, 2]), states[:, 1] + offset * np.sin(states[:, 2])
            gaps = np.hypot(cx - positions[..., 0], cy - positions[..., 1]) - distances[j]
            assert gaps[:, 2:].min() >= -1e-6
    # Solves kept fewer than the 30 obstacles, and one took obstacles in after its first round;
    # of the obstacles kept, each solve held rows at some nodes only.
    assert min(kept) < 30 and any(later > first for first, later in itertools.pairwise(kept) if first < 30)
    assert min(pairs) < 0.5


def test_obstacles_near_the_warm_start_are_those_within_the_margin() -> None:
    scenario = replace(table2_case(0, 0), obstacles=tuple(Obstacle(0.5, ConstantVelocity((x, 5.0))) for x in (10.0, 20.0, 30.0)))
    times = node_times(scenario, 4)
    states = np.zeros((5, 5))
    states[:, 0], states[:, 1] = np.linspace(0.0, 40.0, 5), 9.0  # 4 m above the obstacles' centres
    positions = scenario.obstacle_positions(times)
    distances = np.full((1, 3, 5), 2.5)
    empty = (np.zeros((3, 0, 2)), np.zeros((1, 3, 0)))
    offset = scenario.vehicle.footprint()[0][0]
    # The disc's centre passes (10 + offset, 9) and (20 + offset, 9), 4 m and more from the obstacles.
    near = obstacle_gaps(scenario, states, positions, distances, *empty) < 4.0 - 2.5 + 0.01
    gap_20 = math.hypot(offset, 4.0) - 2.5
    assert near.tolist() == [False, gap_20 < 1.51, False]
    assert (obstacle_gaps(scenario, states, positions, distances, *empty) < 100.0).all()


@pytest.mark.parametrize("seed", [1, 6])
def test_a_screened_solve_through_obstacles_that_join_resumes_from_the_warm_start(seed: int) -> None:
    # The big scene with 60 obstacles and a 0.5 m screening margin: the first screened solution
    # runs through pairs left out. Resumed from it, the elastic rows' penalty kept the plan inside
    # an obstacle (verification_failed); resumed from the warm start, it verifies.
    planner = Planner(PlannerSettings(ocp=replace(OcpSettings(), screen_margin=0.5)))
    scenario = big_scene_case(60, seed)
    result = planner.planner_for(scenario).plan(scenario)
    assert result.status is PlanStatus.SUCCESS, result.summary()
    assert result.trajectory is not None and trajectory_clearance(scenario, result.trajectory, step=1e-2) >= 0.0


def test_a_pair_is_near_where_the_warm_start_passes_within_the_window() -> None:
    # An obstacle parked at (20, 5) and one passing (20, 5) at t = 20 s, 4 s after the warm
    # start's disc does, on a warm start along y = 5 at 1 m/s from x = 4 (nodes 1 s apart).
    parked = Obstacle(0.5, ConstantVelocity((20.0, 5.0)))
    passing = Obstacle(0.5, ConstantVelocity((20.0, 25.0), (0.0, -1.0)))
    scenario = replace(table2_case(0, 0), obstacles=(parked, passing))
    times = node_times(scenario, 40)
    offset = scenario.vehicle.footprint()[0][0]
    states = np.zeros((41, 5))
    states[:, 0], states[:, 1] = 4.0 - offset + times, 5.0
    positions = scenario.obstacle_positions(times)
    distances = np.full((1, 2, 41), 1.0)
    exact, windowed = (node_gaps(scenario, states, positions, distances, window) for window in (0, 5))
    assert exact.shape == (41, 1, 2)
    # At t = 16 s the disc is at the parked obstacle: gap -1 there, growing 1 m a second either side.
    assert exact[16, 0, 0] == pytest.approx(-1.0) and exact[20, 0, 0] == pytest.approx(3.0)
    # At t = 20 s the passing one is where the disc was at 16 s: far at its node, near within 5 s.
    assert exact[20, 0, 1] == pytest.approx(3.0) and windowed[20, 0, 1] == pytest.approx(-1.0)
    assert (windowed <= exact + 1e-12).all()
    # The windowed gap at a node is the least over the nodes 5 either side.
    for k in (0, 3, 20, 40):
        near = slice(max(0, k - 5), min(41, k + 6))
        by_hand = np.hypot(states[near, 0] + offset - positions[1, k, 0], states[near, 1] - positions[1, k, 1]).min() - 1.0
        assert windowed[k, 0, 1] == pytest.approx(by_hand)


def _two_on_the_line(far: int) -> Scenario:
    """Table II's map with obstacles parked on the straight line at x = 12 and 26 m, and ``far``
    more parked in the top corners, out of every plan's way."""
    on_line = [Obstacle(0.6, ConstantVelocity((x, 5.0))) for x in (12.0, 26.0)]
    corners = [Obstacle(0.5, ConstantVelocity((1.0 + 2.0 * (i % 2) + 34.0 * (i // 2 % 2), 9.0))) for i in range(far)]
    return replace(table2_case(0, 0), obstacles=(*on_line, *corners))


def test_casadi_solvers_hold_the_obstacles_nearest_to_the_warm_start(monkeypatch: pytest.MonkeyPatch) -> None:
    # 20 obstacles, screening from 20: fatrop holds rows for the 8 nearest to the warm start; its
    # solution keeps clear of all 20, which the verifier checks.
    monkeypatch.setattr(fsto.ocp, "CASADI_OBSTACLE_SLOTS", 8)
    scenario = _two_on_the_line(18)
    ocp = OcpSettings(solver="fatrop", fallback=())
    assert ProblemShape.of(scenario, ocp).obstacles == 8
    assert ProblemShape.of(scenario, replace(ocp, screen_from=None)).obstacles == 20
    assert ProblemShape.of(scenario, replace(ocp, solver="riccati")).obstacles == 20
    result = Planner(PlannerSettings(ocp=ocp, init="straight")).plan(scenario)
    assert result.success and result.verification is not None and result.verification.passed, result.summary()
    assert result.stage2.solver == "fatrop"


def test_a_casadi_solution_through_a_left_out_obstacle_has_not_converged(monkeypatch: pytest.MonkeyPatch) -> None:
    # One slot: fatrop's rows keep it clear of one of the two obstacles its warm start (the
    # straight line) runs through, and it drives through the other: no solution of the whole problem.
    monkeypatch.setattr(fsto.ocp, "CASADI_OBSTACLE_SLOTS", 1)
    scenario = _two_on_the_line(18)
    ocp = OcpSettings(solver="fatrop", fallback=())
    times = node_times(scenario, ocp.elements)
    problem = TrajectoryProblem(ProblemShape.of(scenario, ocp))
    positions = scenario.obstacle_positions(times)
    solution = problem.solve(scenario, ocp, straight_line_guess(scenario, times), positions, required_distances(scenario, times, ocp))
    assert not solution.converged and "breaks the rows of 1 of the obstacles left out of its 1 slots" in solution.return_status


def test_a_long_horizon_is_planned_on_elements_no_longer_than_max_element_s() -> None:
    # 600 s on the default 80 elements would be 7.5 s each; the plan takes 200 of 3 s, and a
    # planner without the cap plans on its 80.
    scenario = big_scene_case(5, 3, horizon=600.0)
    planner = Planner()
    result = planner.plan(scenario)
    assert planner.elements_for(scenario) == 200 and result.stage2.elements == 200
    assert result.success and result.trajectory is not None and len(result.trajectory.t) == 201, result.summary()
    assert trajectory_clearance(scenario, result.trajectory, step=0.05) >= 0.0
    capless = PlannerSettings(
        ocp=OcpSettings(max_element_s=None, fallback=()), retry_waits=(), retry_moves=(), retry_elements=(), retry_hold=False
    )
    assert Planner(capless).plan(scenario).stage2.elements == 80
    # A warm start must fit the plan's own elements.
    with pytest.raises(fsto.InvalidInputError, match="NE = 200"):
        planner.plan(scenario, warm_start=Guess(np.zeros((81, 5)), np.zeros((80, 2))))
