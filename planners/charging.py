"""How a vehicle charges at a charger stop of π1: the one home of the charging rule.

The plan π1,i gives, per stop, the SOC expected on arrival (SOC_ref) and the planned charge
time; the vehicle departs a charger with SOC_ref + charge time × rate in the plan. Two rules
for what the vehicle does when its actual arrival SOC differs from SOC_ref:

- ``plan_soc`` (default): charge up to the SOC the plan departs with. A vehicle that
  arrives with a surplus charges less (and leaves earlier), one with a deficit charges
  longer; the stretches between charges are independent, so a plan fails only when the
  energy *since the last charge* exceeds the planned bounds of that stretch.
- ``plan_time``: charge for the planned time whatever the arrival SOC; a surplus or a
  deficit carries over to the next stretch.

Both the engine (what the vehicle does) and SA1's forecast π̂1 (what Level 1 expects)
use :func:`charge_at`, so the two never disagree.
"""

from __future__ import annotations

from typing import Literal, get_args

from planners.signals import Stop

ChargingRule = Literal["plan_soc", "plan_time"]
CHARGING_RULES: tuple[str, ...] = get_args(ChargingRule)


def departure_soc(stop: Stop, rate: float, battery: float) -> float:
    """The SOC the plan leaves ``stop`` with: SOC_ref plus the planned charge, capped at full."""
    return min(stop.soc_ref + stop.charge_time * rate, battery)


def charge_at(
    stop: Stop, soc: float, rate: float, battery: float, rule: ChargingRule
) -> tuple[float, float]:
    """(charge duration [s], SOC after charging) at ``stop`` for an arrival with ``soc``."""
    if stop.charge_time <= 0:
        return 0.0, soc
    if rule == "plan_time":
        duration = stop.charge_time
    else:
        duration = max(departure_soc(stop, rate, battery) - soc, 0.0) / rate
    return duration, min(soc + duration * rate, battery)
