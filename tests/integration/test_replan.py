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
    OutputError,
    PredictionNoise,
    Replanner,
    ReplanSettings,
    Scenario,
    State,
    verify,
)
from fsto.cli import main
from fsto.scenarios import big_scene_case, table2_case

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


def test_a_run_with_a_record_streams_the_same_document_and_keeps_no_plans(tmp_path: Path) -> None:
    scenario = table2_case(4, seed=1)
    settings = ReplanSettings(period=4.0, duration=16.0)
    kept = Replanner(replan=settings).run(scenario)
    record = tmp_path / "simulation.json"
    ticks: list[tuple[int, int]] = []
    streamed = Replanner(replan=settings).run(scenario, record=record, progress=lambda done, total: ticks.append((done, total)))
    assert ticks == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert all(c.plan is None for c in streamed.cycles) and all(c.plan is not None for c in kept.cycles)
    assert streamed.executed == kept.executed and streamed.certified_clearance == kept.certified_clearance
    saved = tmp_path / "saved.json"
    kept.save(saved)
    assert json.loads(saved.read_text()) == kept.to_dict()
    written = json.loads(record.read_text())
    # The two runs differ only in their timings.
    assert {k: v for k, v in written.items() if k != "cycles"} == {k: v for k, v in kept.to_dict().items() if k != "cycles"}
    assert [(c["plan"]["status"], c["iterations"], c["plan"]["trajectory"]) for c in written["cycles"]] == [
        (c.status, c.iterations, c.plan.to_dict()["trajectory"]) for c in kept.cycles if c.plan is not None
    ]
    # The record is checked before the run and never replaces a file unless asked to.
    with pytest.raises(OutputError, match="exists"):
        Replanner(replan=settings).run(scenario, record=record, overwrite=False)


def test_run_length_is_bounded_before_the_first_plan(tmp_path: Path) -> None:
    scenario = table2_case(1, seed=0)
    with pytest.raises(InvalidInputError, match=r"20001 cycles, more than the 10000 a run keeps in memory; give it a record file"):
        Replanner(replan=ReplanSettings(period=0.5, duration=10_000.5)).run(scenario)
    with pytest.raises(InvalidInputError, match=r"2000000 cycles, more than the 1000000 a run streams"):
        Replanner(replan=ReplanSettings(period=0.5, duration=1e6)).run(scenario, record=tmp_path / "run.json")
    with pytest.raises(InvalidInputError, match=r"ReplanSettings.period: 80 s is longer than the horizon of 40 s"):
        Replanner(replan=ReplanSettings(period=80.0)).run(scenario)
    assert not (tmp_path / "run.json").exists()


@pytest.mark.slow
def test_a_long_horizon_replans_on_its_plans_elements() -> None:
    # 600 s: plans take 200 elements of 3 s, so a 3 s period is one element.
    scenario = big_scene_case(5, 3, horizon=600.0)
    replanner = Replanner(replan=ReplanSettings(period=3.0, duration=6.0))
    assert replanner.cycles(scenario) == (1, 2)
    run = replanner.run(scenario)
    assert run.safe and [cycle.executed for cycle in run.cycles] == ["plan", "plan"] and run.cycles[1].warm
