"""Docstring examples and the README's Python examples run as tests; the examples of docs/formats.md
are what fsto reads and writes."""

from __future__ import annotations

import doctest
import importlib
import json
import re
from pathlib import Path
from types import ModuleType

import jsonschema
import pytest
from referencing import Registry, Resource

import fsto
from fsto import PlanResult, Replanner, ReplanSettings, scenario_file
from fsto.bench import run_case
from fsto.scenarios import paper_example

ROOT = Path(__file__).parents[2]
README = ROOT / "README.md"
FORMATS = ROOT / "docs" / "formats.md"


# By module path: the package root exports a function named ``verify`` too.
MODULES = ["fsto.planner.pipeline", "fsto.verify", "fsto.model", "fsto.replan", "fsto.result"]


def module(name: str) -> ModuleType:
    return importlib.import_module(name)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    outcome = doctest.testmod(module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert outcome.failed == 0


def test_planner_and_verifier_have_examples() -> None:
    finder = doctest.DocTestFinder()
    assert sum(len(t.examples) for t in finder.find(module("fsto.planner.pipeline"))) >= 8
    assert sum(len(t.examples) for t in finder.find(module("fsto.verify"))) >= 4


@pytest.mark.slow
def test_readme_python_examples_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, str(README), "exec"), {})


def format_examples() -> dict[str, object]:
    """The JSON examples of docs/formats.md by their format (bench records by their pipeline)."""
    blocks = [json.loads(block) for block in re.findall(r"```json\n(.*?)```", FORMATS.read_text(), flags=re.S)]
    return {block.get("format", "bench"): block for block in blocks}


def shape(value: object) -> object:
    """The nested keys of a document: what its fields are, not their values."""
    if isinstance(value, dict):
        return {key: shape(item) for key, item in value.items()}
    return type(value).__name__ if value is None or isinstance(value, (bool, str)) else "number or array"


def test_the_format_examples_are_what_fsto_reads_and_writes() -> None:
    examples = format_examples()
    assert set(examples) == {"fsto.scenario/2", "fsto.fleet/1", "fsto.result/2", "fsto.simulation/2", "bench"}
    # The scenario: valid by the schema, loaded, and written back field for field.
    scenario = examples["fsto.scenario/2"]
    jsonschema.validate(scenario, json.loads((Path(scenario_file.__file__).parent / "scenario.schema.json").read_text()))
    loaded = scenario_file.from_dict(scenario)
    assert len(loaded.obstacles) == 6 and scenario_file.from_dict(scenario_file.to_dict(loaded)) == loaded
    assert len(loaded.static.polygons) == 2 and len(loaded.static.pieces()) == 3
    # The fleet: valid by its schema (with the scenario's definitions), loaded, written back.
    schemas = {
        name: json.loads((Path(scenario_file.__file__).parent / name).read_text()) for name in ("scenario.schema.json", "fleet.schema.json")
    }
    registry = Registry().with_resource("urn:fsto:scenario:2", Resource.from_contents(schemas["scenario.schema.json"]))
    jsonschema.Draft202012Validator(schemas["fleet.schema.json"], registry=registry).validate(examples["fsto.fleet/1"])
    fleet = scenario_file.fleet_from_dict(examples["fsto.fleet/1"])
    assert len(fleet.vehicles) == 2 and fleet.vehicles[1].vehicle.discs == 2
    assert scenario_file.fleet_from_dict(scenario_file.fleet_to_dict(fleet)) == fleet
    # The result: the fields of a plan's document, and it loads.
    written = json.loads(json.dumps(fsto.plan(paper_example()).to_dict()))
    assert shape(examples["fsto.result/2"]) == shape(written)
    assert PlanResult.from_dict(examples["fsto.result/2"]).trajectory is not None  # type: ignore[arg-type]
    # The simulation: a short closed-loop run's fields (the example leaves the cycle's plan out).
    simulation = json.loads(json.dumps(Replanner(replan=ReplanSettings(period=2.0, duration=2.0)).run(paper_example()).to_dict()))
    cycle = simulation["cycles"][0]
    assert shape(examples["fsto.simulation/2"]) == shape(simulation)
    assert shape(examples["fsto.simulation/2"]["cycles"][0]) == shape({**cycle, "plan": None})  # type: ignore[index]
    # A bench record: the fields of fsto's half (the competitor's is shortened).
    record, example = json.loads(json.dumps(run_case(1, 0))), examples["bench"]
    assert set(example) == set(record) and shape(example["fsto"]) == shape(record["fsto"])  # type: ignore[index]
