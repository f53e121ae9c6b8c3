"""Fixtures the integration tests share."""

from __future__ import annotations

from pathlib import Path

import pytest

from fsto.scenarios import paper_example


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    """The paper's example saved as an fsto.scenario/2 file in the test's folder."""
    path = tmp_path / "scenario.json"
    paper_example().save(path)
    return path
