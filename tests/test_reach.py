"""Infeasibility proofs before the solve: sound (no motion beats the reach bound), and used."""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fsto import ConstantVelocity, Obstacle, OcpSettings, Planner, PlannerSettings, PlanStatus, Scenario, State, Vehicle
from fsto.cli import EXIT_CODES
from fsto.ocp import node_times
from fsto.reach import point_reach, travel
from fsto.scenario_file import from_dict
from fsto.scenarios import paper_example, table2_case

HERE = Path(__file__).parent


@given(
    v0=st.floats(0.0, 1.0), a0=st.floats(-1.0, 1.0), theta=st.floats(-4.0, 4.0), phi0=st.floats(-0.35, 0.35),
    controls=st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=40, max_size=40),
    offset=st.floats(-3.0, 3.0),
)
def test_no_euler_motion_within_the_bounds_outruns_the_reach(
    v0: float, a0: float, theta: float, phi0: float, controls: list[tuple[float, float]], offset: float
) -> None:
    """Rolls the OCP's Euler dynamics with bounded (and clipped) controls and checks that a point
    ``offset`` ahead of P never gets farther from its start than the bound says."""
    vehicle = Vehicle(v_max=0.8, a_max=0.6, omega_max=0.3)
    scenario = replace(paper_example(), horizon=8.0, start=State(2.0, 5.0, theta, v=v0 * vehicle.v_max, phi=phi0, a=a0 * vehicle.a_max), vehicle=vehicle)
    times = node_times(scenario, 40)
    h = float(times[1] - times[0])
    bound = point_reach(scenario, travel(scenario, times), np.array([offset]))[0]
    x, y, th, v, phi = scenario.start.x, scenario.start.y, theta, scenario.start.v, scenario.start.phi
    origin = np.array([x + offset * math.cos(th), y + offset * math.sin(th)])
    for k, (a, omega) in enumerate(controls):
        a = scenario.start.a if k == 0 else a * vehicle.a_max
        x, y, th = x + h * v * math.cos(th), y + h * v * math.sin(th), th + h * v * math.tan(phi) / vehicle.wheelbase
        v = float(np.clip(v + h * a, -vehicle.v_max, vehicle.v_max))
        phi = float(np.clip(phi + h * omega * vehicle.omega_max, -vehicle.phi_max, vehicle.phi_max))
        moved = math.hypot(x + offset * math.cos(th) - origin[0], y + offset * math.sin(th) - origin[1])
        assert moved <= bound[k + 1] + 1e-9


def test_a_terminal_row_out_of_reach_is_reported_at_once_instead_of_stalling_fatrop() -> None:
    """Found by the fuzz tests: an obstacle passing at thousands of m/s makes the terminal rows ask
    for 527 m of clearance from a vehicle that can move 5 mm. fatrop's restoration phase never
    returned on it; the proof answers in milliseconds and the solver never runs."""
    scenario = from_dict(json.loads((HERE / "data" / "unreachable_terminal.json").read_text()))
    planner = Planner(PlannerSettings(ocp=OcpSettings(terminal_safety=5.0, fallback=())))
    started = time.perf_counter()
    result = planner.plan(scenario, budget_s=0.5)
    assert result.status is PlanStatus.INFEASIBLE and EXIT_CODES[result.status] == 8
    assert result.stage2.status == "infeasible" and result.stage2.iterations == 0
    assert "526.98" in result.stage2.return_status and "obstacle 0" in result.stage2.return_status
    assert time.perf_counter() - started < 60  # a stall, not a timing goal
    # Without terminal safety the proof is another: the start's centre sits 5 um from the map's
    # edge, closer than the inset every later node must keep, and the vehicle is too slow to get in.
    plain = Planner().plan(scenario, budget_s=0.5)
    assert plain.status is PlanStatus.INFEASIBLE and "inside the map" in plain.stage2.return_status


def test_an_obstacle_parked_on_the_start_makes_the_hard_node_rows_infeasible() -> None:
    base = table2_case(3, 7)
    parked = replace(base, obstacles=(*base.obstacles, Obstacle(3.0, ConstantVelocity((base.start.x + 1.0, base.start.y)))))
    # Stage 1 sees it first; the straight-line start, which skips Stage 1, meets the proof.
    assert Planner().plan(parked).stage1.status == "start_blocked"
    hard = PlannerSettings(init="straight", ocp=OcpSettings(elastic=False))
    assert Planner(hard).plan(base).status is not PlanStatus.INFEASIBLE
    result = Planner(hard).plan(parked)
    assert result.status is PlanStatus.INFEASIBLE and result.trajectory is None
    assert "obstacle 3" in result.stage2.return_status and "t = 0.5 s" in result.stage2.return_status
    # The elastic rows can always be met: the solver runs, and the verifier judges its plan.
    elastic = Planner(PlannerSettings(init="straight")).plan(parked)
    assert elastic.status is not PlanStatus.INFEASIBLE and elastic.stage2.iterations > 0


def test_the_proof_never_blocks_a_plan_that_verifies() -> None:
    """Table II case (3, 702): the rows of node 1 ask 1.5 cm more than the vehicle at rest can give,
    but they carry the elastic slack, and the plan verifies with the true obstacle motion."""
    result = Planner().plan(table2_case(3, 702))
    assert result.success and result.verification is not None and result.verification.min_clearance > 0


def test_an_end_speed_the_controls_cannot_reach_is_infeasible() -> None:
    sprint = replace(paper_example(), horizon=0.5, goal=State(40.0, 5.0, v=1.0))
    result = Planner(PlannerSettings(init="straight")).plan(sprint)
    assert result.status is PlanStatus.INFEASIBLE
    assert "goal's v = 1" in result.stage2.return_status
    reachable = replace(sprint, horizon=2.0, goal=State(1.0, 5.0, v=0.5))
    assert Planner(PlannerSettings(init="straight")).plan(reachable).status is not PlanStatus.INFEASIBLE
