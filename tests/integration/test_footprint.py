"""Several discs along the body instead of the covering circle: in the constraints, the verifier
and the plans."""

from __future__ import annotations

import numpy as np
import pytest

from brute_force import trajectory_clearance
from fsto import ConstantVelocity, MapBounds, Obstacle, Planner, PlanStatus, Scenario, State, Vehicle, verify
from fsto.scenarios import table2_case


def test_verifier_judges_the_footprint_the_vehicle_declares() -> None:
    # Driving straight past a parked obstacle 2.2 m beside the axis: it cuts the covering circle
    # (2 m + 0.5 m), not the body (half width 0.707 m) nor its two discs (radius 1 m).
    obstacle = (Obstacle(0.5, ConstantVelocity((5.707, 2.2))),)
    t = np.linspace(0.0, 10.0, 11)
    states = np.column_stack([t, np.zeros_like(t), np.zeros_like(t), np.ones_like(t), np.zeros_like(t)])
    controls = np.zeros((10, 2))
    reports = {}
    for discs in (1, 2, 3):
        scenario = Scenario(MapBounds(-5, 20, -5, 5), 10.0, State(0, 0, v=1), State(10, 0, v=1), obstacle, Vehicle(discs=discs))
        reports[discs] = verify(scenario, t, states, controls)
    assert reports[1].failures == ("collision",) and reports[1].min_clearance == pytest.approx(-0.3)
    for discs in (2, 3):
        assert reports[discs].passed and reports[discs].min_clearance == pytest.approx(
            2.2 - 0.5 - Vehicle(discs=discs).footprint()[1], abs=1e-3
        )


@pytest.mark.slow
@pytest.mark.parametrize("discs", [2, 3])
def test_disc_footprint_plans_keep_the_body_clear_and_end_nearer_the_goal(discs: int) -> None:
    covering, tight = Planner(), Planner()
    nearer = 0
    for seed in range(8):
        scenario = table2_case(7, seed, Vehicle(discs=discs))
        result = tight.plan(scenario)
        assert result.status is PlanStatus.SUCCESS, (seed, result.summary())
        trajectory = result.trajectory
        assert trajectory is not None
        assert trajectory_clearance(scenario, trajectory, step=2e-3) >= 0.0
        assert trajectory_clearance(scenario, trajectory, step=2e-3, body=True) >= 0.0
        baseline = covering.plan(table2_case(7, seed))
        if baseline.success:
            assert baseline.stage2.cost is not None and result.stage2.cost is not None
            nearer += result.stage2.cost <= baseline.stage2.cost + 1e-6
    assert nearer >= 6, nearer
