"""Hostile and mistaken input, as a user types it: every case ends in one line that names the file
and the field and says what is expected, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fsto
from fsto.cli import main
from fsto.scenario_file import to_dict
from fsto.scenarios import paper_example

Document = dict[str, Any]


def edited(edit: Callable[[Document], None]) -> Document:
    document = json.loads(json.dumps(to_dict(paper_example())))
    edit(document)
    return document


DOCUMENTS: list[tuple[str, Callable[[Document], None], str]] = [
    ("huge map", lambda d: d["map"].update(x_max=1e308), "map.x_max: must be within +-1e+06 (fsto's working range"),
    ("huge speed", lambda d: d["vehicle"].update(v_max=1e200), "vehicle.v_max: must be within +-1e+06"),
    ("tiny horizon", lambda d: d.update(horizon=1e-300), "horizon: must be from 1e-06 to 1e+06 s"),
    ("subnormal a_max", lambda d: d["vehicle"].update(a_max=5e-324), "vehicle.a_max: must be at least 1e-06"),
    (
        "a 401-digit integer",
        lambda d: d["start"].update(x=10**400),
        "start.x: must be within +-1e+06 (fsto's working range, SI units), got an integer of about 401 digits",
    ),
    (
        "1,100 control points",
        lambda d: d["obstacles"][0].update(bezier=[[i * 0.01, 5.0] for i in range(1100)]),
        "obstacles[0].bezier: has 1100 control points, more than 64",
    ),
    ("degrees", lambda d: d["start"].update(theta=90), "(theta 90 is in radians)"),
    ("strings in an array", lambda d: d["obstacles"][0].update(bezier=[["1", "2"], [3, 4]]), "obstacles[0].bezier: must hold numbers only"),
    ("booleans in an array", lambda d: d["obstacles"][0].update(bezier=[[True, 2], [3, 4]]), "obstacles[0].bezier: must hold numbers only"),
    ("bezier and velocity", lambda d: d["obstacles"][0].update(velocity=[1, 0]), "obstacles[0].velocity: does not go with bezier"),
]


@pytest.mark.parametrize("name, edit, message", DOCUMENTS, ids=[case[0] for case in DOCUMENTS])
def test_bad_documents_name_the_file_and_the_field(tmp_path: Path, name: str, edit: Callable[[Document], None], message: str) -> None:
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(edited(edit)))
    run = subprocess.run([sys.executable, "-m", "fsto", "plan", str(path)], capture_output=True, text=True)
    assert run.returncode == 2 and run.stdout == "", name
    (line,) = run.stderr.strip().splitlines()
    assert line.startswith(f"fsto: error: {path}: ") and message in line, line


@pytest.mark.parametrize(
    "text, message",
    [
        ("[1, 2, 3]", ": must be an object, got list"),
        (json.dumps(to_dict(paper_example()))[:-1] + ', "horizon": 5}', ": horizon: is given twice in one object"),
        ('{"format": "fsto.scenario/1", "horizon": ' + "9" * 5000 + "}", "Exceeds the limit"),
    ],
)
def test_malformed_files_name_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str) -> None:
    path = tmp_path / "scenario.json"
    path.write_text(text)
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and message in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", "{scenario}", "--budget-ms", "nan"], "argument --budget-ms: expected a finite number of milliseconds > 0"),
        (["plan", "{scenario}", "--budget-ms", "-5"], "argument --budget-ms"),
        (["plan", "{scenario}", "--budget-ms", "1e300"], "(at most 1e9)"),
        (["simulate", "{scenario}", "--budget-ms", "inf"], "argument --budget-ms"),
        (["bench", "--cases", "-5"], "argument --cases: expected a whole number >= 1, got '-5'"),
        (["bench", "--against", "/nonexistent/runs.jsonl"], "argument --against: no such file: '/nonexistent/runs.jsonl'"),
    ],
)
def test_bad_arguments_are_refused_before_any_work(
    scenario_file: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as usage:
        main([part.format(scenario=scenario_file) for part in argv])
    assert usage.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", "{scenario}", "--terminal-safety", "1e308"], "OcpSettings.terminal_safety: must be a number from 0 to 1e+06"),
        (["simulate", "{scenario}", "--period", "1e308"], "ReplanSettings.period: must be a number of seconds from 1e-06 to 1e+06"),
    ],
)
def test_bad_settings_name_the_field(scenario_file: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    assert main([part.format(scenario=scenario_file) for part in argv]) == 2
    assert message in capsys.readouterr().err


def test_debug_works_after_the_subcommand_too(tmp_path: Path) -> None:
    missing = tmp_path / "missing.json"
    for argv in (["--debug", "plan", str(missing)], ["plan", str(missing), "--debug"]):
        run = subprocess.run([sys.executable, "-m", "fsto", *argv], capture_output=True, text=True)
        assert run.returncode != 0 and "Traceback" in run.stderr and "cannot read scenario file" in run.stderr


def test_the_api_names_what_is_wrong_with_its_arguments() -> None:
    with pytest.raises(fsto.InvalidInputError, match=r"scenario: must be an fsto\.Scenario, got None"):
        fsto.plan(None)  # type: ignore[arg-type]
    with pytest.raises(fsto.ScenarioError, match=r"map: must be an fsto\.MapBounds, got None"):
        replace(paper_example(), map=None)  # type: ignore[arg-type]
    with pytest.raises(
        fsto.ScenarioError, match=r"trajectory: must be a Bezier, Waypoints, Samples, ConstantVelocity or Shifted, got \(5, 15\)"
    ):
        fsto.Obstacle(1.0, (5, 15))  # type: ignore[arg-type]
    with pytest.raises(fsto.ScenarioError, match="got an integer of about 401 digits"):
        fsto.Bezier(np.array([[0.0, 0.0], [1.0, 1.0]]), 10**400)  # type: ignore[arg-type]


def test_a_goal_outside_the_map_is_said_in_the_summary(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    scenario = replace(paper_example(), goal=fsto.State(60.0, 5.0))
    scenario.save(tmp_path / "far.json")
    main(["plan", str(tmp_path / "far.json")])
    assert "m from the goal (the goal lies outside the map)" in capsys.readouterr().out
