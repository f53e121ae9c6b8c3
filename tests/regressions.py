"""The pinned regression cases of data/regressions.json by name, and their plans with the default
settings, planned once per test session."""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fsto import Planner, PlanResult
from fsto.model import Scenario
from fsto.scenarios import table2_case

DATA = Path(__file__).parent / "data"


@dataclass(frozen=True)
class Regression:
    """One pinned Table II case: its outcome with the default settings, why it is pinned, and the
    tests that check what it is there for."""

    name: str
    n_obstacles: int
    seed: int
    expect: dict[str, Any]
    why: str
    tests: tuple[str, ...]

    def scenario(self) -> Scenario:
        return table2_case(self.n_obstacles, self.seed)


def _load() -> dict[str, Regression]:
    cases = json.loads((DATA / "regressions.json").read_text())["cases"]
    return {case["name"]: Regression(**{**case, "tests": tuple(case["tests"])}) for case in cases}


REGRESSIONS = _load()


@functools.cache
def planned(name: str) -> PlanResult:
    """The default planner's result on the named case."""
    return Planner().plan(REGRESSIONS[name].scenario())
