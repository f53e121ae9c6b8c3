"""Infeasibility proofs before the solve: sound (no motion beats the reach bound), about the
vehicle and not the optimal control problem's margins, and used."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from brute_force import exact_motion
from fsto import ConstantVelocity, Obstacle, OcpSettings, Planner, PlannerSettings, PlanStatus, State, Vehicle
from fsto.ocp import node_times
from fsto.reach import point_reach, travel
from fsto.scenario_file import from_dict
from fsto.scenarios import paper_example, table2_case
from regressions import DATA, planned


@given(
    v0=st.floats(-1.0, 1.0),
    a0=st.floats(-1.0, 1.0),
    theta=st.floats(-4.0, 4.0),
    phi0=st.floats(-0.35, 0.35),
    controls=st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=40, max_size=40),
    offset=st.floats(-3.0, 3.0),
)
def test_no_motion_within_the_bounds_outruns_the_reach(
    v0: float, a0: float, theta: float, phi0: float, controls: list[tuple[float, float]], offset: float
) -> None:
    """Drives the kinematic bicycle itself (brute-force RK4) under bounded controls that keep v
    and phi within their bounds, and checks that a point ``offset`` ahead of P never gets farther
    from its start by a node than the bound says."""
    vehicle = Vehicle(v_max=0.8, a_max=0.6, omega_max=0.3)
    h = 8.0 / 40
    v0 = v0 * vehicle.v_max
    a0 = float(np.clip(a0 * vehicle.a_max, (-vehicle.v_max - v0) / h, (vehicle.v_max - v0) / h))
    scenario = replace(paper_example(), horizon=8.0, start=State(2.0, 5.0, theta, v=v0, phi=phi0, a=a0), vehicle=vehicle)
    times = node_times(scenario, 40)
    bound = point_reach(scenario, travel(scenario, times), np.array([offset]))[0]
    held, v, phi = [], v0, phi0
    for k, (a, omega) in enumerate(controls):
        a = a0 if k == 0 else float(np.clip(a * vehicle.a_max, (-vehicle.v_max - v) / h, (vehicle.v_max - v) / h))
        omega = float(np.clip(omega * vehicle.omega_max, (-vehicle.phi_max - phi) / h, (vehicle.phi_max - phi) / h))
        held.append((a, omega))
        v, phi = v + h * a, phi + h * omega
    start = np.array([2.0, 5.0, theta, v0, phi0])
    samples, states = exact_motion(times, start, np.array(held), vehicle.wheelbase, h / 20)
    origin = start[:2] + offset * np.array([math.cos(theta), math.sin(theta)])
    moved = np.hypot(states[:, 0] + offset * np.cos(states[:, 2]) - origin[0], states[:, 1] + offset * np.sin(states[:, 2]) - origin[1])
    at_nodes = np.searchsorted(samples, times - 1e-12)
    assert (moved[at_nodes] <= bound + 1e-9).all()


def test_a_problem_once_claimed_infeasible_plans() -> None:
    """Found by the fuzz tests: an obstacle passing at thousands of m/s made the terminal rows ask
    for 527 m of clearance from a vehicle that can move 1 cm, because its chord error was bounded
    by its top speed at every instant, after it had stopped too; and the start's centre sits 5 um
    from the map's edge, closer than the inset the nodes keep. Both were the optimal control
    problem's margins, not the vehicle's: nothing is infeasible, and the vehicle moves in and
    plans, with terminal safety and without."""
    scenario = from_dict(json.loads((DATA / "unreachable_terminal.json").read_text()))
    for ocp in (OcpSettings(terminal_safety=5.0), OcpSettings()):
        result = Planner(PlannerSettings(ocp=ocp)).plan(scenario, budget_s=0.5)
        assert result.success, result.summary()
        assert result.verification is not None and result.verification.map_violation == 0.0


def test_an_obstacle_parked_on_the_start_is_infeasible_however_the_rows_are_relaxed() -> None:
    base = table2_case(3, 7)
    parked = replace(base, obstacles=(*base.obstacles, Obstacle(3.0, ConstantVelocity((base.start.x + 1.0, base.start.y)))))
    # Stage 1 sees it first; the straight-line start, which skips Stage 1, meets the proof.
    assert Planner().plan(parked).stage1.status == "start_blocked"
    for ocp in (OcpSettings(elastic=False), OcpSettings()):
        settings = PlannerSettings(init="straight", ocp=ocp)
        assert Planner(settings).plan(base).status is not PlanStatus.INFEASIBLE
        result = Planner(settings).plan(parked)
        assert result.status is PlanStatus.INFEASIBLE and result.trajectory is None
        assert "obstacle 3" in result.stage2.return_status and "t = 0 s" in result.stage2.return_status


def test_the_proof_never_blocks_a_plan_that_verifies() -> None:
    """The rows of node 1 ask 1.5 cm more than the vehicle at rest can give, but they carry the
    elastic slack, and the plan verifies with the true obstacle motion."""
    result = planned("unprovable_node_rows")
    assert result.success and result.verification is not None and result.verification.min_clearance > 0


def test_an_end_speed_the_controls_cannot_reach_is_infeasible() -> None:
    sprint = replace(paper_example(), horizon=0.5, goal=State(40.0, 5.0, v=1.0))
    result = Planner(PlannerSettings(init="straight")).plan(sprint)
    assert result.status is PlanStatus.INFEASIBLE
    assert "goal's v = 1" in result.stage2.return_status
    reachable = replace(sprint, horizon=2.0, goal=State(1.0, 5.0, v=0.5))
    assert Planner(PlannerSettings(init="straight")).plan(reachable).status is not PlanStatus.INFEASIBLE


@pytest.mark.parametrize("theta", [math.pi / 2, 0.0, math.pi, -math.pi / 4])
def test_a_start_at_rest_against_the_maps_edge_plans(theta: float) -> None:
    """G 3 mm from the map's edge, closer than the inset the nodes keep: nothing is proved
    infeasible, and the vehicle gets a verified plan, facing the edge, along it or away from it."""
    base, vehicle = paper_example(seed=0), Vehicle()
    gx, gy = base.map.x_min + 0.003, 5.0
    start = State(gx - vehicle.centre_offset * math.cos(theta), gy - vehicle.centre_offset * math.sin(theta), theta)
    result = Planner().plan(replace(base, start=start, obstacles=()))
    assert result.success, result.summary()
    assert result.verification is not None and result.verification.map_violation == 0.0
