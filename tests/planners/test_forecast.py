"""The π̂1 forecast rule shared by SA1 and DM1: SOC ≥ reserve, back by the limit."""

from __future__ import annotations

import numpy as np
import pytest

from planners.forecast import forecast
from planners.problem import ProblemData
from planners.signals import Stop

# depot 0, customer 1, charger 2; every edge 10 s and 30 %
KINDS = ("depot", "customer", "charger")
W = np.full((3, 3), 10.0), np.full((3, 3), 30.0)


def _problem(**kw: float) -> ProblemData:
    return ProblemData(KINDS, *W, fleet_size=1, **kw)  # type: ignore[arg-type]


def test_the_forecast_drives_the_weights_and_charges_by_the_rule() -> None:
    stops = (Stop(0, 100, 0), Stop(2, 70, 10, charge_time=5.0), Stop(1, 55, 25), Stop(0, 25, 35))
    states, ok = forecast(0, stops, 90.0, 3.0, W, _problem(time_limit=100.0), "plan_soc")
    assert ok
    # 90 → 60 at the charger, up to the plan's 85 (25 % at 3 %/s), 55, then 25 at the depot
    assert [(s.node, s.soc) for s in states] == [(2, 60.0), (1, 55.0), (0, 25.0)]
    assert states[-1].time == pytest.approx(3.0 + 10 + 25 / 3 + 10 + 10)
    _, ok_time = forecast(0, stops, 90.0, 3.0, W, _problem(), "plan_time")
    assert ok_time  # 15 % charged: 90 → 60 → 75 → 45 → 15


@pytest.mark.parametrize(
    ("soc", "kw", "feasible"),
    [
        (90.0, {"reserve_soc": 25.0}, True),  # lowest arrival 30 % (at the depot)
        (90.0, {"reserve_soc": 31.0}, False),  # below the reserve on arrival
        (20.0, {"reserve_soc": 25.0}, False),  # already below it at the start
        (90.0, {"time_limit": 19.0}, False),  # back at 20 s
        (90.0, {"time_limit": 20.0}, True),
    ],
)
def test_feasible_is_soc_above_reserve_and_back_by_the_limit(soc, kw, feasible) -> None:
    stops = (Stop(0, 100, 0), Stop(1, 70, 10), Stop(0, 40, 20))
    assert forecast(0, stops, soc, 0.0, W, _problem(**kw), "plan_soc")[1] is feasible
