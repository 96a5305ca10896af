"""DecisionMaker1: the Level 1 plan π1 (cluster-first, exact route-second).

1. Customers no fully charged vehicle can serve and bring back by any walk are set aside
   as unservable (reported, never planned; planners.reach).
2. The rest are split into M groups (planners.clustering).
3. Each vehicle gets the exact best route over its group (planners.routing): most
   customers served, then least tour time, under the upper bounds T̂, Ê.
4. Improvement: relocate / swap moves of customers between groups, each judged by
   exact re-solves of the two groups involved, first improvement accepted, within a
   deterministic work budget (labels the exact re-solves expand); inside a router
   work budget with a deadline (POST /plan) it also stops, with the groups it has, once
   the deadline has passed.
Every plan is checked with the independent evaluator before it is returned.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

from planners.clustering import cluster_customers, dissimilarity
from planners.forecast import forecast
from planners.problem import NodeKind, ProblemData
from planners.reach import unservable_customers
from planners.route_eval import evaluate_plan
from planners.routing import Route, distribute_charge, out_of_time, route_group
from planners.settings import Level1Settings
from planners.signals import EdgeBounds, FleetPlan, Stop, VehiclePlan, VehicleState


def _stops(problem: ProblemData, route: Route, soc0: float, t0: float) -> tuple[Stop, ...]:
    """Expected SOC and time on arrival at each node (eq. planagenti)."""
    stops = []
    soc, clock = soc0, t0
    for k, v in enumerate(route.nodes):
        if k > 0:
            u = route.nodes[k - 1]
            soc -= float(problem.energy[u, v])
            clock += float(problem.time[u, v])
        ct = route.charge_times[k]
        stops.append(Stop(node=v, soc_ref=soc, k_ref=clock, charge_time=ct))
        soc += ct * problem.charge_rate
        clock += ct
    return tuple(stops)


class DecisionMaker1:
    """DM1: plans the fleet's day and re-plans single vehicles."""

    def __init__(self, settings: Level1Settings | None = None) -> None:
        self.settings = settings or Level1Settings()

    def planning_problem(self, problem: ProblemData, model: EdgeBounds | None) -> ProblemData:
        """The problem weighted with the model's upper bounds (or as given if no model)."""
        return problem if model is None else problem.with_weights(*model.upper())

    def _vehicle_plan(
        self, problem: ProblemData, vehicle: int, route: Route, soc0: float, t0: float
    ) -> VehiclePlan:
        plan = VehiclePlan(
            vehicle=vehicle,
            stops=_stops(problem, route, soc0, t0),
            served=route.served,
            feasible=route.feasible,
        )
        ev = evaluate_plan(problem, plan)
        if route.feasible and not ev.feasible:
            raise RuntimeError(f"DM1 produced an infeasible route: {ev.violations}")
        return plan

    def replan(
        self,
        problem: ProblemData,
        state: VehicleState,
        customers: Sequence[int],
        model: EdgeBounds | None = None,
        plan_rest: Sequence[int] = (),
    ) -> VehiclePlan:
        """Re-plan one vehicle from its current node, SOC and time over ``customers``.

        ``customers`` are the vehicle's customers not yet served; ``plan_rest`` the nodes
        the plan in force still visits, from ``state.node`` to the depot (empty if none).
        If no route brings the vehicle home feasibly, the plan is the rescue route of
        :meth:`_rescue`, ``feasible=False``.
        """
        prob = self.planning_problem(problem, model)
        todo = [c for c in customers if c != state.node]
        route = route_group(
            prob,
            todo,
            start_node=state.node,
            start_soc=state.soc,
            start_time=state.time,
            charge_policy=self.settings.charge_policy,
        )
        if not route.feasible:
            expected = None if model is None else problem.with_weights(*model.expected())
            route = self._rescue(prob, state, todo, plan_rest, expected)
        return self._vehicle_plan(prob, state.vehicle, route, state.soc, state.time)

    def _rescue(
        self,
        prob: ProblemData,
        state: VehicleState,
        todo: Sequence[int],
        plan_rest: Sequence[int] = (),
        expected: ProblemData | None = None,
    ) -> Route:
        """The least bad route when none is feasible under the bounds (``feasible=False``).

        The ways out: the rest of the plan in force (what the vehicle would do without the
        re-plan), the direct way home, and each charger with a full charge there and the
        best route on (at a charger: the charge the way home needs, then home).

        1. If some way is still *expected* to succeed (feasible under ``expected``, the
           middle of SA1's bounds, :meth:`EdgeBounds.expected`), the re-plan takes it: the
           plan in force if it is one, else the one that falls short the least under the
           upper bounds. A shortfall under the upper bounds is a risk, not a certainty; a
           way out that is late even under the expected times fails for sure.
        2. Else, if the depot is within the SOC, the direct way home (late, not stranded);
           at a charger, the charge the way home needs and home.
        3. Else every way falls short of energy under the upper bounds, and the rescue
           takes the one that falls short the least (the highest lowest SOC), so a re-plan
           never trades the plan in force for a way out the bounds rate worse.
        """
        node, depot = state.node, prob.depot
        home = (node,) if node == depot else (node, depot)

        def go_home(charge: float = 0.0) -> Route:
            return Route(home, (charge,) + (0.0,) * (len(home) - 1), (), float("inf"), False)

        def lowest_soc(route: Route) -> float:
            return min(s.soc_ref for s in _stops(prob, route, state.soc, state.time))

        home_energy = float(prob.energy[node, depot])
        at_charger = node in prob.chargers
        if at_charger:  # the router already tried every charge here: what home needs, go
            need = home_energy + prob.reserve_soc - state.soc
            room = prob.battery_capacity - state.soc
            homeward = go_home(min(max(need, 0.0), room) / prob.charge_rate)
        else:
            homeward = go_home()
        rest = tuple(plan_rest)
        kept = None
        if len(rest) > 1 and rest[0] == node and rest[-1] == depot:
            charges = distribute_charge(prob, rest, state.soc, self.settings.charge_policy)
            served = tuple(v for v in rest[1:] if prob.kinds[v] is NodeKind.CUSTOMER)
            kept = Route(rest, charges, served, float("inf"), False)
        ways = [] if at_charger else [
            self._via_charger(prob, state, todo, c)
            for c in sorted(prob.chargers, key=lambda j: (float(prob.energy[node, j]), j))
        ]  # fmt: skip
        ways += [w for w in (kept, homeward) if w is not None]
        if expected is not None:
            hopeful = [w for w in ways if self._succeeds(expected, w, state)]
            if kept in hopeful:
                return kept
            if hopeful:
                return max(hopeful, key=lowest_soc)
        if not prob.chargers or at_charger or state.soc - home_energy >= prob.reserve_soc - 1e-9:
            return homeward
        return max(ways, key=lowest_soc)  # the first of equals: chargers, cheapest first

    @staticmethod
    def _succeeds(problem: ProblemData, route: Route, state: VehicleState) -> bool:
        """``route`` from the vehicle's state keeps SOC ≥ reserve and is back by the limit
        under ``problem``'s weights (with the route's own charge times: ``plan_time``)."""
        stops = _stops(problem, route, state.soc, state.time)
        weights = (problem.time, problem.energy)
        return forecast(state.vehicle, stops, state.soc, state.time, weights, problem,
                        "plan_time")[1]  # fmt: skip

    def _via_charger(
        self, prob: ProblemData, state: VehicleState, todo: Sequence[int], charger: int
    ) -> Route:
        """To ``charger``, a full charge there, then the best route on over ``todo``."""
        node = state.node
        arrival = state.soc - float(prob.energy[node, charger])
        charge = (prob.battery_capacity - arrival) / prob.charge_rate
        on = route_group(
            prob,
            todo,
            start_node=charger,
            start_soc=prob.battery_capacity,
            start_time=state.time + float(prob.time[node, charger]) + charge,
            charge_policy=self.settings.charge_policy,
        )
        charges = (0.0, charge + on.charge_times[0], *on.charge_times[1:])
        served = on.served if on.feasible else ()
        return Route((node, *on.nodes), charges, served, float("inf"), False)

    def plan(
        self,
        problem: ProblemData,
        model: EdgeBounds | None = None,
        states: Sequence[VehicleState] | None = None,
        customers: Sequence[int] | None = None,
    ) -> FleetPlan:
        """π1 for the whole fleet; by default every vehicle starts full at the depot at 0 s."""
        prob = self.planning_problem(problem, model)
        m = prob.fleet_size
        if states is None:
            states = [VehicleState(i, prob.depot, prob.battery_capacity, 0.0) for i in range(m)]
        if len(states) != m:
            raise ValueError(f"states: need one per vehicle ({m}), got {len(states)}")
        todo = list(prob.customers if customers is None else customers)
        bad = set(unservable_customers(prob))
        unservable = tuple(c for c in todo if c in bad)
        todo = [c for c in todo if c not in bad]
        groups = cluster_customers(prob, todo, m, self.settings.clustering_restarts)
        cache: dict[tuple[int, frozenset[int]], Route] = {}

        def solve(i: int, group: Sequence[int]) -> tuple[Route, int]:
            """Vehicle i's exact route over ``group`` and the labels this call expanded
            (0 when the group was solved before)."""
            key = (i, frozenset(group))
            if key in cache:
                return cache[key], 0
            st = states[i]
            route = cache[key] = route_group(
                prob,
                sorted(group),
                start_node=st.node,
                start_soc=st.soc,
                start_time=st.time,
                charge_policy=self.settings.charge_policy,
            )
            return route, route.work

        routes = [solve(i, g)[0] for i, g in enumerate(groups)]
        groups, routes = self._improve(prob, groups, routes, solve)
        plans = tuple(
            self._vehicle_plan(prob, i, r, states[i].soc, states[i].time)
            for i, r in enumerate(routes)
        )
        served = {c for p in plans for c in p.served}
        return FleetPlan(
            plans=plans,
            unserved=tuple(c for c in todo if c not in served),
            unservable=unservable,
            groups=tuple(tuple(g) for g in groups),
        )

    def _improve(
        self,
        prob: ProblemData,
        groups: list[list[int]],
        routes: list[Route],
        solve: Callable[[int, Sequence[int]], tuple[Route, int]],
    ) -> tuple[list[list[int]], list[Route]]:
        """Relocate / swap improvement with exact re-solves, first improvement, budgeted."""
        budget = self.settings.improvement_budget
        d = dissimilarity(prob)

        def value(rs: Sequence[Route]) -> tuple[int, float]:
            return (
                sum(len(r.served) for r in rs),
                -sum(r.tour_time if r.feasible else 0.0 for r in rs),
            )

        def centre(g: Sequence[int]) -> int:
            return min(g, key=lambda m: (sum(d[m, x] for x in g), m))

        improved = True
        while improved and budget > 0:
            improved = False
            cur = value(routes)
            centres = [centre(g) if g else prob.depot for g in groups]
            moves: list[tuple[float, int, int, int | None, int]] = []
            for a, b in itertools.permutations(range(len(groups)), 2):
                for u in groups[a]:
                    # Boundary customers first: closer to b's centre than to a's.
                    gain = float(d[u, centres[b]] - d[u, centres[a]])
                    if u not in routes[a].served:
                        gain -= 1e12  # an unserved customer is the first to try elsewhere
                    moves.append((gain, a, u, None, b))
                    if a < b:
                        for w in groups[b]:
                            g2 = gain + float(d[w, centres[a]] - d[w, centres[b]])
                            moves.append((g2, a, u, w, b))
            moves.sort(key=lambda mv: (mv[0], mv[1], mv[2], -1 if mv[3] is None else mv[3]))
            # Then pairs relocated together (a single move may not pay off on its own,
            # e.g. when the optimum gives one vehicle most of the customers).
            pairs: list[tuple[float, int, int, int, int]] = []
            for a, b in itertools.permutations(range(len(groups)), 2):
                for u, w in itertools.combinations(groups[a], 2):
                    gain = float(
                        d[u, centres[b]] - d[u, centres[a]] + d[w, centres[b]] - d[w, centres[a]]
                    )
                    pairs.append((gain, a, u, w, b))
            pairs.sort()
            tries: list[tuple[float, int, int | tuple[int, int], int | None, int]] = [
                *moves, *((g, a, (u, w), None, b) for g, a, u, w, b in pairs)
            ]  # fmt: skip
            # (gain, from a, the customer(s) moved, the one swapped back or None, to b)
            for _, a, moved, back, b in tries:
                # out of time: the plan so far is the answer (a re-solve past the deadline
                # is a cut search, a beam each: hundreds of them ran seconds past it)
                if budget <= 0 or out_of_time():
                    break
                us = moved if isinstance(moved, tuple) else (moved,)
                ga = [x for x in groups[a] if x not in us] + ([back] if back is not None else [])
                gb = [x for x in groups[b] if x != back] + list(us)
                # A customer a's route leaves out is dropped from a at no cost.
                keep_a = back is None and not set(us) & set(routes[a].served)
                ra, work_a = (routes[a], 0) if keep_a else solve(a, ga)
                rb, work_b = solve(b, gb)
                budget -= work_a + work_b  # only new exact solves spend budget
                trial = list(routes)
                trial[a], trial[b] = ra, rb
                if value(trial) > (cur[0], cur[1] + 1e-9):
                    groups = [list(g) for g in groups]
                    groups[a], groups[b] = sorted(ga), sorted(gb)
                    routes = trial
                    improved = True
                    break
        return groups, routes
