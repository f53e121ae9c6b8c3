"""Docstring examples and the README's Python examples run as tests."""

from __future__ import annotations

import doctest
import importlib
import re
from pathlib import Path
from types import ModuleType

import pytest

README = Path(__file__).parents[2] / "README.md"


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
