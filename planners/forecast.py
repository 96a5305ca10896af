"""The forecast x̄1 of a plan's remaining stops (π̂1, Sec. III), and when it is feasible.

One rule for SA1 (is the plan in force still feasible under the current model m̂1?) and for
DM1 (will a way out of a re-plan succeed?): from the vehicle's SOC and time at the first of
``stops``, drive each next edge at the given weights (T, E), charge at each stop by
:func:`planners.charging.charge_at`; the plan is feasible if **SOC ≥ reserve** at the start
and on every arrival and the vehicle is **back by the time limit** after its last charge.
``planners.route_eval`` checks plans independently of this (its own arithmetic).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from planners.charging import ChargingRule, charge_at
from planners.problem import ProblemData
from planners.signals import Stop, VehicleState

TOL = 1e-9  # SOC % and s: rounding of the sums, not a margin


def forecast(
    vehicle: int,
    stops: Sequence[Stop],
    soc: float,
    time: float,
    weights: tuple[np.ndarray, np.ndarray],
    problem: ProblemData,
    rule: ChargingRule,
) -> tuple[tuple[VehicleState, ...], bool]:
    """(x̄1 on arrival at ``stops[1:]``, feasible) from ``soc`` and ``time`` at ``stops[0]``.

    ``weights`` are (T, E) per edge; ``problem`` gives the reserve, the time limit and the
    charger (rate, capacity); ``rule`` is how the vehicle charges at a stop.
    """
    t_w, e_w = weights
    rate, cap = problem.charge_rate, problem.battery_capacity
    ok = soc >= problem.reserve_soc - TOL
    wait, soc = charge_at(stops[0], soc, rate, cap, rule)
    clock = time + wait
    states = []
    for a, b in itertools.pairwise(stops):
        soc -= float(e_w[a.node, b.node])
        clock += float(t_w[a.node, b.node])
        states.append(VehicleState(vehicle, b.node, soc, clock))
        ok &= soc >= problem.reserve_soc - TOL
        wait, soc = charge_at(b, soc, rate, cap, rule)
        clock += wait
    ok &= clock <= problem.time_limit + TOL
    return tuple(states), bool(ok)
