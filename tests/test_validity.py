"""Validity thresholds, their ``[validity]`` overrides, and the verdict of a run's metrics."""

from __future__ import annotations

import math

import pytest

from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.sim.scenario import parse_scenario
from hybrid_qp.validity import CHECKS, ValidityThresholds, verdict

GOOD = {"max_penetration_m": 0.001, "max_hover_m": 0.0, "max_body_jump_m": 0.004,
        "max_body_jump_rad": math.radians(0.4), "fallback_fraction": 0.0,
        "rate_violation_steps": 0, "limit_violation_steps": 0, "tip_over_events": 0}


def _scenario(validity: dict | None = None):
    data = {"name": "flat", "robot": "silo4", "duration": 1.0, "dt": 0.01,
            "terrain": {"kind": "flat"}}
    if validity is not None:
        data["validity"] = validity
    return parse_scenario(data, "flat.toml")


def test_defaults_are_the_acceptance_thresholds() -> None:
    t = ValidityThresholds()
    assert (t.penetration_m, t.hover_m, t.jump_m) == (0.002, 0.002, 0.005)
    assert t.jump_rad == pytest.approx(math.radians(0.5))
    assert (t.discontinuity_m, t.discontinuity_rad) == (0.02, pytest.approx(math.radians(5)))
    assert t.degraded_fallback_fraction == 0.05
    assert {c.limit for c in CHECKS} <= set(t.as_dict())


def test_every_check_holding_is_completed() -> None:
    v = verdict(GOOD, ValidityThresholds())
    assert v.status == "completed" and v.violations == () and v.not_checked == ()


@pytest.mark.parametrize("check", [c for c in CHECKS if c.name != "fallback_fraction"],
                         ids=lambda c: c.name)
def test_one_violated_check_is_named(check) -> None:
    limit = getattr(ValidityThresholds(), check.limit)
    v = verdict({**GOOD, check.metric: limit * 2 + 1}, ValidityThresholds())
    assert v.status == "completed:violations"
    assert [x["check"] for x in v.violations] == [check.name]
    assert v.violations[0]["limit"] == limit


def test_fallback_beyond_five_percent_is_degraded_and_lists_the_rest() -> None:
    v = verdict({**GOOD, "fallback_fraction": 0.06, "max_hover_m": 0.01}, ValidityThresholds())
    assert v.status == "completed:degraded"
    assert [x["check"] for x in v.violations] == ["hover", "fallback_fraction"]
    assert verdict({**GOOD, "fallback_fraction": 0.05}, ValidityThresholds()).status \
        == "completed"


def test_a_metric_not_logged_is_not_checked_not_passed_as_zero() -> None:
    v = verdict({**GOOD, "rate_violation_steps": None}, ValidityThresholds())
    assert v.status == "completed" and v.not_checked == ("rate_violations",)
    v = verdict({k: val for k, val in GOOD.items() if k != "max_hover_m"}, ValidityThresholds())
    assert v.not_checked == ("hover",)


def test_scenario_validity_table_overrides_and_converts_degrees() -> None:
    assert _scenario().validity == ValidityThresholds()
    t = _scenario({"penetration_m": 0.01, "jump_deg": 2.0, "discontinuity_deg": 10.0,
                   "rate_violations": 3}).validity
    assert t.penetration_m == 0.01 and t.rate_violations == 3
    assert t.jump_rad == pytest.approx(math.radians(2.0))
    assert t.discontinuity_rad == pytest.approx(math.radians(10.0))
    assert t.hover_m == ValidityThresholds().hover_m


@pytest.mark.parametrize("table, field", [
    ({"hover_m": -0.001}, "validity.hover_m"),
    ({"discontinuity_m": 0.0}, "validity.discontinuity_m"),
    ({"degraded_fallback_fraction": 1.5}, "validity.degraded_fallback_fraction"),
    ({"rate_violations": 0.5}, "validity.rate_violations"),
    ({"hover": 0.001}, "validity.hover"),
])
def test_bad_validity_values_name_the_field(table, field) -> None:
    with pytest.raises(ScenarioError) as ei:
        _scenario(table)
    assert ei.value.field == field and "flat.toml" in str(ei.value.source)
