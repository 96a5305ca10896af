"""The charging rule at a charger stop of π1 (planners.charging)."""

from __future__ import annotations

import pytest

from planners.charging import charge_at, departure_soc
from planners.problem import ProblemData
from planners.signals import Stop

STOP = Stop(node=3, soc_ref=20.0, k_ref=50.0, charge_time=10.0)  # departs with 20 + 30 = 50


@pytest.mark.parametrize(("arrival", "wait"), [(20.0, 10.0), (35.0, 5.0), (5.0, 15.0), (60.0, 0.0)])
def test_plan_soc_charges_up_to_the_planned_departure_soc(arrival: float, wait: float) -> None:
    duration, soc = charge_at(STOP, arrival, 3.0, 100.0, "plan_soc")
    assert duration == pytest.approx(wait)
    assert soc == pytest.approx(max(arrival, 50.0))  # a surplus is kept, never drained


@pytest.mark.parametrize("arrival", [5.0, 20.0, 60.0, 95.0])
def test_plan_time_charges_for_the_planned_time_capped_at_full(arrival: float) -> None:
    duration, soc = charge_at(STOP, arrival, 3.0, 100.0, "plan_time")
    assert duration == 10.0
    assert soc == pytest.approx(min(arrival + 30.0, 100.0))


def test_no_planned_charge_means_no_wait_under_either_rule() -> None:
    stop = Stop(node=3, soc_ref=20.0, k_ref=50.0)
    for rule in ("plan_soc", "plan_time"):
        assert charge_at(stop, 10.0, 3.0, 100.0, rule) == (0.0, 10.0)


def test_departure_soc_is_capped_at_a_full_battery() -> None:
    assert departure_soc(Stop(3, 90.0, 0.0, charge_time=10.0), 3.0, 100.0) == 100.0


def test_problem_data_rejects_an_unknown_charging_rule() -> None:
    edges = {(0, 1): (1.0, 1.0)}
    with pytest.raises(ValueError, match="charging: must be one of"):
        ProblemData.from_edges(("depot", "customer"), edges, charging="whenever")
