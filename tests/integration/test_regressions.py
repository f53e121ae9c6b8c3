"""Every pinned regression case of tests/data/regressions.json keeps its outcome with the default
settings, and names tests that exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from fsto import PlanResult
from regressions import REGRESSIONS, planned

TESTS = Path(__file__).parents[1]


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_a_pinned_case_keeps_its_outcome(name: str) -> None:
    result, expect = planned(name), REGRESSIONS[name].expect
    outcome = {
        "status": result.status.value,
        "stage1": result.stage1.status.value,
        "retries": result.stage1.retries,
        "elements": result.stage2.elements,
        "hold": result.stage1.hold,
        "mode": result.stage1.mode,
    }
    assert outcome == expect, f"{name}: {REGRESSIONS[name].why}\n{result.summary()}"
    assert result.success == (expect["status"] == "success")
    assert PlanResult.from_json(result.to_json()) == result


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_a_pinned_case_names_the_tests_that_use_it(name: str) -> None:
    for test in REGRESSIONS[name].tests:
        file, function = test.split("::")
        (path,) = TESTS.glob(f"*/{file}")
        source = path.read_text()
        assert re.search(rf"^def {function}\(", source, flags=re.M), test
        assert f'"{name}"' in source, f"{test} does not use the case {name!r}"
