"""Worlds beyond the paper's: the rover and delivery presets and a 100-customer world.

One run of each (sequential, one core each, in a fresh process so that its peak memory is
its own): wall time, the Level 0 / Level 1 / plant / engine shares as bench_engine reports
them, DM1's planning time per day, customers served per day and failures, peak RSS. Writes
the section ``worlds`` of docs/benchmarks.md.

    .venv/bin/python -m bench.bench_worlds [DAYS_ROVER] [DAYS_DELIVERY] [DAYS_100]
    .venv/bin/python -m bench.bench_worlds phases N_VEHICLES   # DM1's phases only, printed
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import sys
from typing import Any

from bench._report import machine_line, write_section

SCALE_WORLD = {  # 100 customers, generated: depot at the centre, 8 chargers, 6 vehicles
    "n_customers": 100,
    "n_chargers": 8,
    "n_vehicles": 6,
    "grid_size": 300.0,
    "time_limit": 200.0,
    "depot_at_center": True,
}


def _config(name: str, days: int) -> Any:
    from sim.presets import preset

    if name == "100 customers":
        return preset("paper").with_overrides(world=SCALE_WORLD, days=days)
    return preset(name).with_overrides(days=days)


def _measure(name: str, days: int, out: Any) -> None:
    from sim.engine import run
    from sim.world import generate_world, unreachable_customers

    cfg = _config(name, days)
    res = run(cfg)
    t = res.timing
    out.put(
        {
            "name": name,
            "days": days,
            "world": cfg.world,
            "unreachable": len(unreachable_customers(generate_world(cfg.world, cfg.seed))),
            "timing": t,
            "served": res.served_per_day(),
            "planning": [d.planning_s for d in res.days],
            "failed": sum(d.failures for d in res.days),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        }
    )


def _dm1_phases(n_vehicles: int = SCALE_WORLD["n_vehicles"]) -> dict[str, Any]:
    """DM1's day-1 plan on the 100-customer world, phase by phase (CPU seconds)."""
    import time

    from planners.clustering import cluster_customers
    from planners.dm1 import DecisionMaker1
    from planners.reach import unservable_customers
    from planners.routing import route_group
    from planners.sa1 import SituationalAwareness1
    from planners.settings import Level1Settings
    from sim.world import WorldConfig, generate_world, planning_problem

    cfg = WorldConfig(**{**SCALE_WORLD, "n_vehicles": n_vehicles})
    world = generate_world(cfg, 0)
    t_lo, t_hi, e_lo, e_hi = world.prior_bounds()
    l1 = Level1Settings()
    model = SituationalAwareness1(world.n_nodes, (t_lo, t_hi), (e_lo, e_hi), l1).model()
    prob = DecisionMaker1(l1).planning_problem(planning_problem(world), model)
    out: dict[str, Any] = {}
    t = time.process_time()
    bad = set(unservable_customers(prob))
    out["reach"] = time.process_time() - t
    todo = [c for c in prob.customers if c not in bad]
    t = time.process_time()
    groups = cluster_customers(prob, todo, cfg.n_vehicles, l1.clustering_restarts)
    out["clustering"] = time.process_time() - t
    out["groups"] = []
    for g in groups:
        t = time.process_time()
        r = route_group(prob, sorted(g), start_node=0, start_soc=cfg.battery, start_time=0.0)
        out["groups"].append((len(g), len(r.served), r.work, time.process_time() - t))
    for budget in (0, l1.improvement_budget):
        dm1 = DecisionMaker1(Level1Settings(improvement_budget=budget))
        t = time.process_time()
        fleet = dm1.plan(planning_problem(world), model)
        out[f"plan {budget}"] = (time.process_time() - t, sum(len(p.served) for p in fleet.plans))
    return out


def main(days_rover: int = 5, days_delivery: int = 3, days_scale: int = 2) -> None:
    ctx = mp.get_context("spawn")
    rows = []
    for name, days in (
        ("rover", days_rover),
        ("delivery", days_delivery),
        ("100 customers", days_scale),
    ):
        queue = ctx.Queue()
        proc = ctx.Process(target=_measure, args=(name, days, queue))
        proc.start()
        rows.append(queue.get())
        proc.join()
        r = rows[-1]
        print(f"{name}: wall {r['timing'].wall_s:.1f} s, served {r['served']}", flush=True)
    lines = [
        "## Worlds beyond the paper's (rover, delivery, 100 customers)",
        "",
        machine_line(),
        "",
        "One run of each, P_E 0.95, seed 0, `never` re-planning, traces recorded, each in its "
        "own process one after the other (the machine is shared: wall times vary with its "
        "load). *rover* and *delivery* are the presets of the world files "
        "`sim/worlds/data/rover.toml` and `delivery.toml` (docs/world.md); *100 customers* is "
        f"a generated world ({', '.join(f'{k} {v}' for k, v in SCALE_WORLD.items())}). Shares "
        "as in *Engine*: Level 0 = SA0/DM0 calls, Level 1 = SA1/DM1 calls (day plans, "
        "arrivals), plant = true-plant steps, engine = the rest. *DM1 per day*: the day's "
        "plan (clustering, routing, improvement). Peak RSS: the run's process.",
        "",
        "| world | nodes (customers, chargers, vehicles) | beyond reach | days | wall [s] | "
        "Level 0 | Level 1 | plant | engine | DM1 per day [s] | served per day | failed "
        "vehicle-days | peak RSS [MB] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t, w = r["timing"], r["world"]
        wall = t.wall_s
        lines.append(
            f"| {r['name']} | {1 + w.n_customers + w.n_chargers} ({w.n_customers}, "
            f"{w.n_chargers}, {w.n_vehicles}) | {r['unreachable']} | {r['days']} | {wall:.1f} | "
            f"{100 * t.level0_s / wall:.0f} % | {100 * t.level1_s / wall:.0f} % | "
            f"{100 * t.plant_s / wall:.1f} % | {100 * t.engine_s / wall:.1f} % | "
            f"{', '.join(f'{p:.2f}' for p in r['planning'])} | {r['served']} | {r['failed']} | "
            f"{r['peak_mb']:.0f} |"
        )
    ph = _dm1_phases()
    budget = max(int(k.split()[1]) for k in ph if k.startswith("plan "))
    (b0, n0), (b1, n1) = ph["plan 0"], ph[f"plan {budget}"]
    groups = ph["groups"]
    lines += [
        "",
        "Where DM1's time goes on the 100-customer world (day-1 plan under the priors, CPU "
        f"seconds in this process): reach (unservable customers) {ph['reach']:.2f} s, "
        f"clustering {ph['clustering']:.2f} s into groups of "
        f"{', '.join(str(g[0]) for g in groups)}, then the exact route of each group:",
        "",
        "| group size | served | labels expanded | CPU [s] |",
        "|---|---|---|---|",
        *(f"| {n} | {sv} | {work} | {cpu:.2f} |" for n, sv, work, cpu in groups),
        "",
        f"The whole plan: {b0:.1f} s without the improvement (budget 0, {n0} customers "
        f"planned), {b1:.1f} s with the default budget of {budget} labels ({n1} planned). "
        "So the exact per-vehicle router on groups of 15 customers is the cost (its labels "
        "grow exponentially with the group; on the paper preset's groups of ~10 the "
        "improvement's whole budget costs ~0.15 s, planners/settings.py), not the clustering "
        "or the reach test. The improvement's label "
        "budget is checked between moves, so its first move (two re-solves of ~15-customer "
        "groups, several times the budget) spends it. Nothing in DM1 bounds one group's exact "
        "solve: the router's own work budget (issue 18) is where to bound it. Until then the "
        "cost is set by customers per vehicle (here 100 / 6 ≈ 17 before the reach test). The "
        "service refuses this world by default: it accepts at most `HIERCTL_MAX_CUSTOMERS` = "
        "60 customers and `HIERCTL_MAX_VEHICLES` = 10 vehicles per run (and a world file at "
        "most 200 customers, 20 chargers, 20 vehicles, whatever the settings).",
    ]
    lines += [
        "",
        "Reproduce: `.venv/bin/python -m bench.bench_worlds "
        f"{days_rover} {days_delivery} {days_scale}`.",
    ]
    write_section("worlds", "\n".join(lines))


if __name__ == "__main__":
    if sys.argv[1:2] == ["phases"]:
        print(_dm1_phases(int(sys.argv[2])))
    else:
        main(*(int(a) for a in sys.argv[1:]))
