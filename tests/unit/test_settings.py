"""Every bad setting is an InvalidInputError that names its field and what it must be."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pytest

from fsto import InvalidInputError, OcpSettings, PlannerSettings, PredictionNoise, ReplanSettings, SearchSettings, Tolerances
from fsto._core import Stage2Options
from fsto.scenarios import table2_case

BAD: list[tuple[Any, dict[str, Any], str]] = [
    (OcpSettings, {"elements": 1}, "OcpSettings.elements: must be an integer from 2 to 10000, got 1"),
    (OcpSettings, {"elements": 10**400}, "OcpSettings.elements: must be an integer from 2 to 10000, got an integer of about 401 digits"),
    (OcpSettings, {"terminal_safety": 1e308}, "OcpSettings.terminal_safety: must be a number from 0 to 1e"),
    (OcpSettings, {"elements": True}, "OcpSettings.elements"),
    (OcpSettings, {"scheme": "rk45"}, "OcpSettings.scheme"),
    (OcpSettings, {"substeps": 0}, "OcpSettings.substeps"),
    (OcpSettings, {"max_element_s": 0.0}, "OcpSettings.max_element_s"),
    (OcpSettings, {"integration_tolerance": math.nan}, "OcpSettings.integration_tolerance"),
    (OcpSettings, {"solver": "snopt"}, "OcpSettings.solver"),
    (OcpSettings, {"safety_margin": -1.0}, "OcpSettings.safety_margin"),
    (OcpSettings, {"terminal_safety": math.inf}, "OcpSettings.terminal_safety"),
    (OcpSettings, {"elastic": "yes"}, "OcpSettings.elastic: must be True or False"),
    (OcpSettings, {"max_iterations": 0}, "OcpSettings.max_iterations"),
    (OcpSettings, {"tolerance": 0.0}, "OcpSettings.tolerance"),
    (OcpSettings, {"fallback": ["ipopt"]}, "OcpSettings.fallback"),
    (OcpSettings, {"collision_rows": "squared"}, "OcpSettings.collision_rows: the riccati solver imposes distance collision rows only"),
    (OcpSettings, {"terminal_samples": 1}, "OcpSettings.terminal_samples"),
    (OcpSettings, {"restart_barrier": -1.0}, "OcpSettings.restart_barrier"),
    (OcpSettings, {"elastic_penalty": 0.0}, "OcpSettings.elastic_penalty"),
    (SearchSettings, {"dx": 0.0}, "SearchSettings.dx: must be a finite number > 0"),
    (SearchSettings, {"moves": "sideways"}, "SearchSettings.moves"),
    (SearchSettings, {"mode": "exact"}, "SearchSettings.mode"),
    (SearchSettings, {"samples_per_step": 0}, "SearchSettings.samples_per_step"),
    (SearchSettings, {"start_wait": -1}, "SearchSettings.start_wait"),
    (SearchSettings, {"max_memory_bytes": 0}, "SearchSettings.max_memory_bytes"),
    (PlannerSettings, {"init": "rough"}, "PlannerSettings.init"),
    (PlannerSettings, {"retry_waits": (math.nan,)}, "PlannerSettings.retry_waits"),
    (PlannerSettings, {"retry_moves": ("sideways",)}, "PlannerSettings.retry_moves"),
    (PlannerSettings, {"retry_elements": (1,)}, "PlannerSettings.retry_elements"),
    (PlannerSettings, {"static_moves": "sideways"}, "PlannerSettings.static_moves"),
    (PlannerSettings, {"retry_hold": "yes"}, "PlannerSettings.retry_hold"),
    (PlannerSettings, {"retry_straight": 1}, "PlannerSettings.retry_straight"),
    (Tolerances, {"dynamics": -1.0}, "Tolerances.dynamics"),
    (Tolerances, {"sample_step": 0.0}, "Tolerances.sample_step"),
    (Tolerances, {"max_samples": 0}, "Tolerances.max_samples"),
    (ReplanSettings, {"period": 0.0}, "ReplanSettings.period"),
    (ReplanSettings, {"duration": math.nan}, "ReplanSettings.duration"),
    (ReplanSettings, {"budget_s": -1.0}, "ReplanSettings.budget_s"),
    (PredictionNoise, {"speed_sigma": -0.1}, "PredictionNoise.speed_sigma"),
    (Stage2Options, {"tolerance": 0.0}, "tolerance: must be finite and > 0"),
    (Stage2Options, {"barrier_linear": 1.5}, "barrier_linear: must lie in (0, 1)"),
]


@pytest.mark.parametrize(("cls", "fields", "message"), BAD, ids=[f"{cls.__name__}-{next(iter(fields))}" for cls, fields, _ in BAD])
def test_a_bad_setting_names_its_field(cls: Any, fields: dict[str, Any], message: str) -> None:
    with pytest.raises(InvalidInputError, match="^" + message.replace(".", r"\.").replace("(", r"\(").replace(")", r"\)")):
        cls(**fields)


def test_the_defaults_are_valid_and_the_solver_options_read_back() -> None:
    for cls in (OcpSettings, SearchSettings, PlannerSettings, Tolerances, ReplanSettings, PredictionNoise):
        cls()
    options = Stage2Options(max_iterations=40, proximal=1e-7)
    assert (options.max_iterations, options.proximal, options.tolerance) == (40, 1e-7, 1e-6)
    with pytest.raises(TypeError, match='no option "speed"'):
        Stage2Options(speed=1.0)


@pytest.mark.parametrize(
    ("horizon", "max_element_s", "expected"),
    [(40.0, 3.0, 80), (240.0, 3.0, 80), (241.0, 3.0, 81), (600.0, 3.0, 200), (600.0, None, 80), (1e6, 3.0, 10_000)],
)
def test_a_plan_discretizes_long_horizons_on_elements_of_at_most_max_element_s(
    horizon: float, max_element_s: float | None, expected: int
) -> None:
    scenario = replace(table2_case(1, 0), horizon=horizon)
    assert OcpSettings(max_element_s=max_element_s).elements_for(scenario) == expected
    assert OcpSettings.paper().elements_for(scenario) == 80
