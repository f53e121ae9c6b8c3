"""Closed-loop replanning: the executed motion, its honesty about safety, warm re-solves."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from brute_force import trajectory_clearance
from fsto import (
    ConstantVelocity,
    InvalidInputError,
    MapBounds,
    Obstacle,
    PredictionNoise,
    Replanner,
    ReplanSettings,
    Scenario,
    State,
    verify,
)
from fsto.cli import main
from fsto.scenarios import table2_case

PERIOD = 2.0


def test_closed_loop_run_executes_verified_plans_warm_and_safely() -> None:
    scenario = table2_case(6, seed=2)
    run = Replanner(replan=ReplanSettings(period=PERIOD)).run(scenario)
    assert len(run.cycles) == 20 and [c.time for c in run.cycles] == pytest.approx(np.arange(20) * PERIOD)
    assert all(c.status == "success" and c.executed == "plan" for c in run.cycles)
    # After the first plan, replans start from the previous one shifted and end verified from there.
    assert not run.cycles[0].warm and sum(c.warm for c in run.cycles[1:]) >= 17
    executed = run.executed
    assert executed.t[0] == 0.0 and executed.t[-1] == pytest.approx(scenario.horizon) and len(executed.t) == 81
    # The executed motion is one trajectory of the model: starts at the start, obeys dynamics and
    # bounds, and keeps clear of the obstacles' true motion (checked by brute force too).
    check = verify(scenario, executed.t, executed.states, executed.controls, require_in_map=True)
    assert {"dynamics", "bounds", "map", "collision"}.isdisjoint(check.failures), check
    np.testing.assert_allclose(executed.states[0], [0.0, 5.0, 0.0, 0.0, 0.0])
    assert run.safe and run.certified_clearance is not None and run.certified_clearance >= 0.0
    assert trajectory_clearance(scenario, executed, step=2e-3) >= run.certified_clearance
    # Each cycle's plan began where the vehicle was.
    for cycle in run.cycles:
        assert cycle.plan is not None and cycle.plan.trajectory is not None
        k = round(cycle.time / 0.5)
        np.testing.assert_allclose(cycle.plan.trajectory.states[0], executed.states[k], atol=1e-9)


@pytest.mark.slow
def test_noise_is_seeded_and_changes_the_predictions() -> None:
    scenario = table2_case(3, seed=0)
    settings = ReplanSettings(period=4.0, duration=12.0, noise=PredictionNoise(0.3, seed=7))
    first, again = (Replanner(replan=settings).run(scenario) for _ in range(2))
    assert first.executed == again.executed
    exact = Replanner(replan=ReplanSettings(period=4.0, duration=12.0)).run(scenario)
    assert not np.allclose(first.executed.states, exact.executed.states)


def test_a_vehicle_run_over_at_the_start_brakes_and_is_reported_unsafe() -> None:
    # A large obstacle drives through the start within the first second: no plan exists.
    scenario = Scenario(
        MapBounds(0, 40, 0, 10), 10.0, State(1, 5), State(30, 5), (Obstacle(3.0, ConstantVelocity((10.0, 5.0), (-10.0, 0.0))),)
    )
    run = Replanner(replan=ReplanSettings(period=PERIOD)).run(scenario)
    assert run.cycles[0].status == "search_failed" and run.cycles[0].executed == "brake"
    assert not run.safe and run.certified_clearance is not None and run.certified_clearance < 0


def test_period_must_be_whole_elements() -> None:
    with pytest.raises(InvalidInputError, match=r"whole number of NLP elements of 0\.5 s"):
        Replanner(replan=ReplanSettings(period=0.7)).run(table2_case(1, 0))
    with pytest.raises(InvalidInputError, match="period"):
        ReplanSettings(period=-1.0)


@pytest.mark.slow
def test_simulate_command_writes_a_run_that_show_animates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario_file = tmp_path / "scenario.json"
    table2_case(2, seed=4).save(scenario_file)
    code = main(["simulate", str(scenario_file), "--period", "4", "--duration", "20", "--output", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and "5 cycles every 4 s" in out and "closed loop: safe" in out
    document = json.loads((tmp_path / "simulation.json").read_text())
    assert document["format"] == "fsto.simulation/2" and len(document["cycles"]) == 5 and len(document["executed"]["t"]) == 41
    pytest.importorskip("PIL")
    gif, png = tmp_path / "run.gif", tmp_path / "run.png"
    assert main(["show", str(scenario_file), str(tmp_path / "simulation.json"), "--image", str(gif)]) == 0
    assert main(["show", str(scenario_file), str(tmp_path / "simulation.json"), "--image", str(png)]) == 0
    from PIL import Image

    with Image.open(gif) as animation:
        assert animation.n_frames == 61
    assert png.stat().st_size > 10_000
