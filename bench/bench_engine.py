"""Engine benchmark: the full 20-day paper run per P_E, wall time, real-time factor, shares.

Run: .venv/bin/python -m bench.bench_engine [DAYS] [ROUNDS]   (writes section `engine` of
docs/benchmarks.md; ROUNDS > 1 repeats each run and keeps the fastest, as the machine is shared)
Runs are sequential (one core) so the shares are not distorted by a parallel run.
"""

from __future__ import annotations

import os
import sys
import time

from bench._report import machine_line, write_section
from sim.engine import run
from sim.presets import preset
from sim.results import RunResult
from sim.world import generate_world

TARGET_S = 60.0


def level0_checks(res: RunResult, cfg) -> tuple[int, int, int, int, int, int, int, int, float]:
    """Level 0 inside the engine, over the whole run.

    (pairs, rises): consecutive traversals of the same directed edge by the same vehicle from
    the same predecessor, both with feasible batch plans, and how many took > 1 step longer;
    (same, same_rises): the subset where Level 0's model α̂ and SOC_ref were unchanged;
    (checked, below): node arrivals whose plan held under the true α (on every edge so far,
    α_true × Level 0's planned path length fitted in the planned energy bound), and how many
    of them arrived below SOC_ref; (below_alpha, beyond, worst): how many of those had a true
    α above Level 0's α̂ on the edge (Level 0 then plans with too low a rate and can only come
    close), how many were short by more than the SOC of the arrival tolerance (α_true ×
    node_tolerance: a node counts as reached anywhere within it, so path lengths, and arrival
    SOCs, are defined only up to that), and the largest shortfall.
    """
    dt = cfg.level0.dt
    world = generate_world(cfg.world, cfg.seed)
    last: dict[tuple[int, int, int, int], tuple[float, float, float]] = {}
    pairs = rises = same = same_rises = checked = below = below_alpha = beyond = 0
    tol = cfg.level0.node_tolerance
    worst = 0.0
    for day in res.days:
        alpha = world.alpha_for_day(day.day)
        for v in day.vehicles:
            for k, tr in enumerate(v.traversals):
                pred = v.traversals[k - 1].from_node if k else -1
                key = (v.vehicle, pred, tr.from_node, tr.to_node)
                if tr.arrived and not tr.soc_violated and not tr.restarts:
                    if key in last:
                        t0, a0, s0 = last[key]
                        rose = tr.executed_time > t0 + dt + 1e-9
                        pairs += 1
                        rises += rose
                        if a0 == tr.alpha_hat and abs(s0 - tr.soc_ref) < 1e-9:
                            same += 1
                            same_rises += rose
                    last[key] = (tr.executed_time, tr.alpha_hat, tr.soc_ref)
            plan, ok = v.plans[0], True
            for k in range(1, min(len(v.visits), len(plan.nodes))):
                a, b = plan.nodes[k - 1], plan.nodes[k]
                tr = v.traversals[k - 1]
                start = plan.soc_ref[k - 1] + cfg.world.charge_rate * plan.charge_time[k - 1]
                path = tr.planned_energy / tr.alpha_hat
                ok &= alpha[a, b] * path <= start - plan.soc_ref[k]
                if ok and start <= cfg.world.battery:
                    checked += 1
                    short = v.visits[k].planned_soc - v.visits[k].soc
                    if short > 1e-6:
                        below += 1
                        below_alpha += tr.alpha_true > tr.alpha_hat
                        beyond += short > tr.alpha_true * tol
                        worst = max(worst, short)
    return pairs, rises, same, same_rises, checked, below, below_alpha, beyond, worst


def main(days: int = 20, rounds: int = 1) -> None:
    # runs are deterministic: every round gives the same result, only the wall time varies
    # (a shared machine); the table keeps each P_E's fastest round, and lists all of them
    best: dict[float, tuple] = {}
    walls: dict[float, list[float]] = {0.95: [], 0.5: []}
    cpus: dict[float, float] = {}
    load = os.getloadavg()[0]
    for _ in range(rounds):
        for pe in (0.95, 0.5):
            cfg = preset("paper").with_overrides(p_e=pe, days=days)
            cpu0 = time.process_time()
            res = run(cfg)
            cpu = time.process_time() - cpu0  # this process's CPU: robust to other jobs' load
            t = res.timing
            walls[pe].append(t.wall_s)
            if pe not in best or t.wall_s < best[pe][1].wall_s:
                best[pe] = (pe, t, res.served_per_day(), level0_checks(res, cfg))
                cpus[pe] = cpu
            print(f"P_E {pe}: wall {t.wall_s:.1f} s, rtf {t.real_time_factor:.0f}, served "
                  f"{res.served_per_day()}", flush=True)  # fmt: skip
    rows = [best[0.95], best[0.5]]
    lines = [
        "## Engine (sim)",
        "",
        machine_line(),
        "",
        f"The full `paper` preset ({days} days, 2 vehicles, 20 customers), `never` re-planning, "
        f"traces recorded; {rounds} round(s) per P_E, alternating, the table shows each P_E's "
        "fastest (every round computes the same run; *rounds* lists each round's wall time). "
        "Target: ≤ 60 s wall per run. Real-time factor = "
        "simulated vehicle-seconds (both vehicles, start of day to end of tour) per wall second. "
        "Shares: Level 0 = SA0/DM0 calls (batch OCP + LMPC steps), Level 1 = SA1/DM1 calls "
        "(day plans, arrival events, re-plans), plant = true-plant steps, engine = the rest "
        "(SimPy events, recording, result assembly). CPU = the process's CPU time of the "
        "run: about wall minus the time it waited for a core, the figure to compare when the "
        f"machine is shared (1-minute load average {load:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores).",
        "",
        "| P_E | wall [s] | CPU [s] | rounds [s] | target | control steps | sim. vehicle-s | "
        "real-time factor | Level 0 | Level 1 | plant | engine |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for pe, t, _, _ in rows:
        w = t.wall_s
        each = ", ".join(f"{x:.1f}" for x in walls[pe])
        lines.append(
            f"| {pe:g} | {w:.1f} | {cpus[pe]:.1f} | {each} | "
            f"{'met' if w <= TARGET_S else 'MISSED'} | "
            f"{t.control_steps} | "
            f"{t.simulated_vehicle_s:.0f} | {t.real_time_factor:.0f}× | "
            f"{100 * t.level0_s / w:.0f} % | {100 * t.level1_s / w:.0f} % | "
            f"{100 * t.plant_s / w:.1f} % | {100 * t.engine_s / w:.1f} % |"
        )
    lines += [
        "",
        "Level 0 inside the engine (same runs): consecutive traversals of one directed edge by "
        "one vehicle from the same predecessor with feasible batch plans (all of them, and those "
        "with α̂ and SOC_ref unchanged), and node arrivals whose plan held under the true α "
        "(α_true × Level 0's planned path within the planned energy on every edge so far). "
        f"A node counts as reached within {cfg.level0.node_tolerance:g} m of it, so an arrival "
        "SOC is defined only up to α_true × that distance; the column *beyond tolerance* counts "
        "the shortfalls larger than that.",
        "",
        "| P_E | repeated traversals | time rose > 1 step | same α̂, SOC_ref | rose > 1 step | "
        "arrivals checked | below SOC_ref | of which α_true > α̂ | beyond tolerance | "
        "largest shortfall [SOC] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for pe, _, _, (pairs, rises, same, same_rises, checked, below, b_alpha, bey, worst) in rows:
        lines.append(
            f"| {pe:g} | {pairs} | {rises} | {same} | {same_rises} | {checked} | {below} | "
            f"{b_alpha} | {bey} | {worst:.3f} |"
        )
    lines += ["", f"Reproduce: `.venv/bin/python -m bench.bench_engine {days} {rounds}`."]
    write_section("engine", "\n".join(lines))


if __name__ == "__main__":
    main(
        int(sys.argv[1]) if len(sys.argv) > 1 else 20, int(sys.argv[2]) if len(sys.argv) > 2 else 1
    )
