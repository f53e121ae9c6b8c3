"""The command line and the pictures, run headless."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from PIL import Image

from fsto import ConstantVelocity, Obstacle, OcpSettings, Planner, PlannerSettings, PlanResult, PlanStatus, Scenario, plot
from fsto.cli import EXIT_CODES, describe, main
from fsto.scenario_file import to_dict
from fsto.scenarios import paper_example
from regressions import REGRESSIONS, planned


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--output", str(directory)]) == 0
    return directory


def image_size(path: Path) -> tuple[int, int]:
    with Image.open(path) as image:
        image.load()
        return image.size


def test_demo_writes_scenario_result_and_figures(demo_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = PlanResult.load(demo_dir / "result.json")
    assert result.status is PlanStatus.SUCCESS and result.verification is not None and result.verification.passed
    # Figure sizes are figsize x 110 dpi.
    expected = {"obstacles.png": (1100, 407), "occupancy.png": (1430, 550), "plan.png": (1430, 935), "profiles.png": (990, 880)}
    for name, size in expected.items():
        assert image_size(demo_dir / name) == size, name
    assert main(["demo", "--seed", "0"]) == 0
    out = capsys.readouterr().out
    for phrase in (
        "status: success",
        "stage 1: found",
        "iterations on 80 elements",
        "m from the goal",
        "minimum clearance",
        "verifier: passed",
    ):
        assert phrase in out
    assert "runs," not in out  # no retry


def test_the_summary_says_how_many_runs_a_plan_took_and_on_how_many_elements() -> None:
    # Verifies only on 160 elements (tests/data/regressions.json).
    text = describe(REGRESSIONS["elements_retry"].scenario(), planned("elements_retry"))
    assert "status: success" in text and "; the last of 7 runs, " in text and "iterations on 160 elements" in text, text
    assert "holding" not in text
    # Verifies only from a rough path that holds at the start.
    held = describe(REGRESSIONS["hold_through_obstacle"].scenario(), planned("hold_through_obstacle"))
    assert "(31 nodes expanded), holding at the start through an obstacle there; the last of 8 runs" in held


def test_plan_exit_codes_and_json(demo_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario_file = demo_dir / "scenario.json"
    capsys.readouterr()
    assert main(["plan", str(scenario_file), "--json", "--result", str(tmp_path / "r.json"), "--plot", str(tmp_path / "p.png")]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["format"] == "fsto.result/2" and printed["success"] is True
    assert PlanResult.load(tmp_path / "r.json").to_dict()["trajectory"] == printed["trajectory"]
    assert image_size(tmp_path / "p.png") == (1430, 935)
    # The published formulation's explicit-Euler nodes are not the motion of its controls.
    assert main(["plan", str(scenario_file), "--paper"]) == 5
    assert "verifier: rejects dynamics, drift" in capsys.readouterr().out

    blocked = replace(paper_example(), obstacles=(Obstacle(1.0, ConstantVelocity((2.0, 5.0))),))
    blocked.save(tmp_path / "blocked.json")
    assert main(["plan", str(tmp_path / "blocked.json")]) == 3
    # The straight-line start leads IPOPT through an obstacle (the paper's competitor).
    capsys.readouterr()
    assert main(["plan", str(scenario_file), "--init", "straight", "--solver", "ipopt"]) == 5
    assert "stage 1: skipped" in (out := capsys.readouterr().out) and "verifier: rejects collision" in out


def test_nlp_failure_has_its_own_code_and_the_fallback_rescues_it() -> None:
    result = Planner(PlannerSettings(ocp=OcpSettings(max_iterations=2, fallback=(), restart_barrier=None))).plan(paper_example())
    assert result.status is PlanStatus.NLP_FAILED and EXIT_CODES[result.status] == 4
    assert result.stage2.attempts == 1 and result.stage2.iterations <= 3
    # The Riccati solver's restart gets the same 2 iterations, as does every retry; the fallback
    # solvers' attempt, fatrop with the fallback cap, rescues it.
    rescued = Planner(PlannerSettings(ocp=OcpSettings(max_iterations=2))).plan(paper_example())
    assert rescued.success and rescued.stage2.attempts == 1 and rescued.stage2.solver == "fatrop"
    assert rescued.stage1.retries > 1


@pytest.mark.parametrize(
    "content, needle",
    [
        (None, "cannot read scenario file"),
        ('{"format": "fsto.scenario/1",', "not valid JSON"),
        (json.dumps({**to_dict(paper_example()), "horizon": -1.0}), "horizon: must be a finite number > 0"),
    ],
)
def test_bad_input_is_one_line_without_traceback(tmp_path: Path, content: str | None, needle: str) -> None:
    path = tmp_path / "scenario.json"
    if content is not None:
        path.write_text(content)
    run = subprocess.run([sys.executable, "-m", "fsto", "plan", str(path)], capture_output=True, text=True)
    assert run.returncode == 2
    assert needle in run.stderr and len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr
    debug = subprocess.run([sys.executable, "-m", "fsto", "--debug", "plan", str(path)], capture_output=True, text=True)
    assert debug.returncode != 0 and "Traceback" in debug.stderr


def test_show_draws_png_and_gif(demo_dir: Path, tmp_path: Path) -> None:
    scenario, result = demo_dir / "scenario.json", demo_dir / "result.json"
    assert main(["show", str(scenario), "--image", str(tmp_path / "s.png")]) == 0
    assert image_size(tmp_path / "s.png") == (1100, 407)
    assert main(["show", str(scenario), str(result), "--image", str(tmp_path / "r.png")]) == 0
    assert image_size(tmp_path / "r.png") == (1430, 935)
    plot.animate(paper_example(), PlanResult.load(result), tmp_path / "a.gif", frames=4)
    with Image.open(tmp_path / "a.gif") as gif:
        assert gif.size == (800, 280) and gif.n_frames == 4
    assert main(["show", str(scenario), str(tmp_path / "missing.json"), "--image", str(tmp_path / "x.png")]) == 2


def test_help_documents_the_exit_codes() -> None:
    run = subprocess.run([sys.executable, "-m", "fsto", "plan", "--help"], capture_output=True, text=True, check=True)
    for line in ("3  Stage 1 found no path", "4  Stage 2", "5  the verifier", "10  a verified trajectory that ends farther"):
        assert line in run.stdout


def test_a_plan_that_ends_short_of_the_goal_tolerance_has_its_own_status_and_code(
    demo_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario_file = str(demo_dir / "scenario.json")
    capsys.readouterr()
    # The demo's goal is at the map's edge, where the body's centre may not go: it ends about 3 m short.
    assert main(["plan", scenario_file, "--goal-tolerance", "1"]) == EXIT_CODES[PlanStatus.GOAL_NOT_REACHED] == 10
    out = capsys.readouterr().out
    assert "status: goal_not_reached" in out and "verifier: passed" in out
    assert "m from the goal (at the goal the body's centre would lie outside the map, where it may not go), farther than the 1 m" in out
    assert main(["plan", scenario_file, "--goal-tolerance", "5"]) == 0
    assert "within the 5 m goal tolerance" in capsys.readouterr().out
    for bad in ("-1", "nan", "inf"):
        with pytest.raises(SystemExit):
            main(["plan", scenario_file, "--goal-tolerance", bad])
        assert "expected a finite number of metres from 0 to 1e6" in capsys.readouterr().err


def test_the_warehouse_demo_plans_among_shelves_and_writes_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--scene", "warehouse", "--seed", "1", "--output", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "warehouse (seed 1): 10 movers, 8 shelf polygons and a map image (17 convex pieces in all)" in out
    assert "status: success" in out
    scenario = Scenario.load(tmp_path / "out" / "scenario.json")
    assert len(scenario.static.polygons) == 8 and scenario.static.maps[0].occupied.shape == (80, 120)
    assert PlanResult.load(tmp_path / "out" / "result.json").success
    assert image_size(tmp_path / "out" / "plan.png")[0] == 1430
