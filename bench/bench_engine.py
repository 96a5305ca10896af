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
from sim.quality import day_quality_of, run_quality
from sim.results import RunResult

TARGET_S = 60.0


def level0_checks(res: RunResult, cfg) -> tuple[int, int, int, int, int, int, int, int, float]:
    """Level 0 inside the engine, over the whole run (sim/quality.py is their one home).

    (pairs, rises): consecutive traversals of the same directed edge by the same vehicle from
    the same predecessor, both with feasible batch plans, and how many took > 1 step longer;
    (same, same_rises): the subset where Level 0's model α̂ and SOC_ref were unchanged;
    (checked, below): node arrivals whose plan held under the true α, and how many arrived
    below SOC_ref; (below_alpha, beyond, worst): how many of those had a true α above α̂,
    how many were short by more than the arrival tolerance's SOC, and the largest shortfall.
    """
    q = run_quality(day_quality_of(d, cfg) for d in res.days)
    return (
        q["repeated_traversals"],
        q["time_rises"],
        q["repeated_same_model"],
        q["time_rises_same_model"],
        q["arrivals_checked"],
        q["arrivals_below"],
        q["arrivals_below_alpha_above"],
        q["arrivals_below_beyond_tol"],
        q["worst_shortfall"],
    )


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
