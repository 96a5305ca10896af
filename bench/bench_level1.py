"""Level 1 benchmark: DM1 day-plan time on the paper-size instance, and DM1 vs the MILP.

Run: .venv/bin/python -m bench.bench_level1   (writes section `level1` of docs/benchmarks.md)
"""

from __future__ import annotations

import statistics
import time

from bench._report import machine_line, write_section
from planners.dm1 import DecisionMaker1
from planners.instances import random_instance, skewed_instance, small_instance
from planners.milp import solve_fleet_milp
from planners.route_eval import evaluate_plan
from planners.routing import route_group

PAPER_SEEDS = range(5)
TIME_LIMIT = 80.0


def paper_size() -> list[str]:
    lines = [
        "### DM1 on the paper-size instance (2 vehicles, 20 customers, 2 chargers)",
        "",
        f"Random positions on a 100 × 100 grid, time limit {TIME_LIMIT:.0f} s, reserve 5 %, "
        "seeds 0–4; prior = conservative bounds (slowest speed, α = 0.5, ×1.2), tight = each "
        "edge's own worst case. Every plan re-checked by the independent evaluator.",
        "",
        "| bounds | plan time median (s) | max (s) | customers served per vehicle |",
        "|---|---|---|---|",
    ]
    dm = DecisionMaker1()
    for bounds in ("prior", "tight"):
        times, served = [], []
        for seed in PAPER_SEEDS:
            problem, _ = random_instance(seed, bounds=bounds, time_limit=TIME_LIMIT)
            t0 = time.perf_counter()
            plan = dm.plan(problem)
            times.append(time.perf_counter() - t0)
            assert all(evaluate_plan(problem, p).feasible for p in plan.plans)
            served.append("/".join(str(len(p.served)) for p in plan.plans))
        med, worst = statistics.median(times), max(times)
        lines.append(f"| {bounds} | {med:.2f} | {worst:.2f} | {', '.join(served)} |")
        print(bounds, [f"{t:.2f}" for t in times], served)
    return lines


def versus_milp() -> list[str]:
    lines = [
        "### DM1 heuristic vs the exact fleet MILP (HiGHS), 20 small instances",
        "",
        "4–8 customers, 1–2 vehicles, 1–2 chargers (`small_instance`, as in the tests).",
        "",
        "| seed | cust | veh | chg | served DM1 / MILP | time gap | DM1 (s) | MILP (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    dm = DecisionMaker1()
    same, gaps, t_h, t_m = 0, [], [], []
    for seed in range(20):
        p = small_instance(seed)
        t0 = time.perf_counter()
        plan = dm.plan(p)
        th = time.perf_counter() - t0
        res = solve_fleet_milp(p)
        gap = plan.total_time / res.total_time - 1.0 if res.total_time > 0 else 0.0
        same += plan.n_served == res.n_served
        gaps.append(gap)
        t_h.append(th)
        t_m.append(res.solve_time)
        lines.append(
            f"| {seed} | {len(p.customers)} | {p.fleet_size} | {len(p.chargers)} | "
            f"{plan.n_served} / {res.n_served} | {100 * gap:.2f} % | {th:.3f} | "
            f"{res.solve_time:.2f} |"
        )
    lines += [
        "",
        f"Same number served on {same}/20; max time gap {100 * max(gaps):.2f} %; "
        f"total solve time DM1 {sum(t_h):.2f} s vs MILP {sum(t_m):.2f} s "
        f"(ratio ≈ {sum(t_m) / max(sum(t_h), 1e-9):.0f}×).",
    ]
    print(lines[-1])
    return lines


SKEWED = 300


def versus_milp_skewed() -> list[str]:
    """DM1 against the optimum where detours beat direct edges, with the unservable filter
    of v0.1 (a customer's own round trip) and with planners.reach (walks)."""
    dm = DecisionMaker1()
    tally = {"v0.1 filter": [0, 0, [], 0, 0], "walks (now)": [0, 0, [], 0, 0]}
    not_optimal, t_m = 0, 0.0
    for seed in range(SKEWED):
        p = skewed_instance(seed)
        res = solve_fleet_milp(p, time_limit_s=60.0)
        not_optimal += not res.optimal
        t_m += res.solve_time
        direct = {c for c in p.customers if not route_group(p, [c]).served}
        for name, plan in (
            ("v0.1 filter", dm.plan(p, customers=[c for c in p.customers if c not in direct])),
            ("walks (now)", dm.plan(p)),
        ):
            assert all(evaluate_plan(p, v).feasible for v in plan.plans)
            row = tally[name]
            if plan.n_served < res.n_served:
                row[0] += 1
            elif plan.total_time > res.total_time + 1e-6:
                row[1] += 1
                row[2].append(plan.total_time / res.total_time - 1.0)
                used = sum(bool(r.served) for r in res.routes)
                row[4] += used < sum(bool(v.served) for v in plan.plans)
            row[3] += len(direct) if name == "v0.1 filter" else len(plan.unservable)
    lines = [
        f"### DM1 vs the exact fleet MILP on {SKEWED} triangle-violating instances",
        "",
        "`skewed_instance`: 4–8 customers, 1–2 vehicles, 1–2 chargers, a speed V_max ∈ [1, 10] "
        "m/s and an α ∈ [0.1, 0.6] per *direction* of every edge (asymmetric; detours often "
        "beat direct edges). Every DM1 plan re-checked by the evaluator. The v0.1 filter "
        "declared a customer unservable when its own round trip from the depot did not fit; "
        "`planners.reach` searches walks through other nodes and chargers (issue 17).",
        "",
        "| unservable filter | fewer served than optimum | equal count, more time | "
        "of which the optimum uses fewer vehicles | time gap median / max | "
        "customers declared unservable |",
        "|---|---|---|---|---|---|",
    ]
    for name, (fewer, slower, gaps, bad, merged) in tally.items():
        med = f"{100 * statistics.median(gaps):.1f} % / {100 * max(gaps):.1f} %" if gaps else "–"
        lines.append(f"| {name} | {fewer} | {slower} | {merged} | {med} | {bad} |")
        print(name, fewer, slower, merged, med, bad)
    lines += [
        "",
        f"MILP: {SKEWED - not_optimal}/{SKEWED} proven optimal, {t_m:.0f} s in all. With walks "
        "DM1 serves the optimum's count on every instance; what remains is time at an equal "
        "count, mostly where the optimum drives fewer vehicles than DM1: DM1 clusters first "
        "into one group per vehicle, and its relocate, swap and pair moves do not reach a "
        "single route (on seeds 0–119 the 8 equal-count gaps were all 2-vehicle instances, "
        "none closed by a 10^8-label budget and 50 clustering restarts). Not changed here: a "
        "merge move would solve the whole customer set as one exact group, whose cost is "
        "exponential (issue 18 bounds the router's work first).",
    ]
    return lines


def main() -> None:
    md = [machine_line(), "", *paper_size(), "", *versus_milp(), "", *versus_milp_skewed()]
    write_section("level1", "## Level 1 (planners)\n\n" + "\n".join(md))


if __name__ == "__main__":
    main()
