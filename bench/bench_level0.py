"""Level 0 benchmark: LMPC step time, batch time and converged edge time per back end.

Run: .venv/bin/python -m bench.bench_level0   (writes section `level0` of docs/benchmarks.md)
"""

from __future__ import annotations

import numpy as np

from bench._report import machine_line, write_section
from controllers.agent import Level0Agent
from controllers.sa0 import SituationalAwareness0
from controllers.settings import Level0Settings
from sim.edge_experiment import EdgeExperimentConfig, run_edge_experiment

BACKENDS = {
    "rti + qpOASES": Level0Settings(backend="rti", qp_solver="qpoases"),
    "rti + OSQP": Level0Settings(backend="rti", qp_solver="osqp"),
    "IPOPT (converged)": Level0Settings(backend="ipopt"),
    # the default LMPC with the batch OCP on fatrop instead of IPOPT (issue 19)
    "rti + qpOASES, batch on fatrop": Level0Settings(batch_solver="fatrop"),
}
EDGES = [(30.0, 10.0, 0.0), (50.0, 8.0, 0.0), (120.0, 5.0, 0.0), (60.0, 6.0, 1.5)]
ITERATIONS = 4


def main() -> None:
    rows = []
    for name, settings in BACKENDS.items():
        agent = Level0Agent(settings)
        steps_ms, lmpc_ms, batch_ms, ratios, turn_ratios, fallbacks = [], [], [], [], [], 0
        for r, (length, v_max, heading) in enumerate(EDGES):
            cfg = EdgeExperimentConfig(
                length=length,
                heading=heading,
                v_max=v_max,
                iterations=ITERATIONS,
                seed=r,
                soc_ref=20.0,
            )
            agent.sa0 = SituationalAwareness0(0.5, settings.dt)  # fresh SA0/SS per edge
            agent.dm0.safe_sets.clear()
            res = run_edge_experiment(cfg, agent)
            t_min = res["analytic_min_time"]
            for it in res["iterations"]:
                batch_ms.append(it["batch_solve_ms"])
                fallbacks += it["fallbacks"]
                steps_ms += it["step_ms"]
                lmpc_ms += it["lmpc_ms"]
            last = res["iterations"][-1]
            (ratios if heading == 0.0 else turn_ratios).append(last["executed_time"] / t_min)
        rows.append((name, steps_ms, lmpc_ms, batch_ms, ratios, turn_ratios, fallbacks))
        print(name, "done")
    lines = [
        "## Level 0 (bench/bench_level0.py)",
        "",
        machine_line(),
        "",
        f"Edges (length m, V_max m/s, heading rad): {EDGES}; {ITERATIONS} traversals each, "
        "true α = 0.3, SOC 100 → SOC_ref 20. LMPC = the solve alone, per control step, every "
        "traversal; step = the whole Level 0 step as the engine sees it (NN selection of the "
        "safe set, solve, π0); batch = eq. (llocgen) per traversal (IPOPT; fatrop in the last "
        "row); T/T_min = executed time of the last traversal over the analytic bang-bang minimum.",
        "",
        "| LMPC back end | LMPC median ms | LMPC p95 | LMPC p99 | LMPC max | step median ms | "
        "step p99 | batch median ms | batch max | T/T_min aligned (max) | T/T_min turning | "
        "fallbacks |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, st, lm, bt, ra, tr, fb in rows:
        st, lm = np.array(st), np.array(lm)
        lines.append(
            f"| {name} | {np.median(lm):.3f} | {np.percentile(lm, 95):.3f} | "
            f"{np.percentile(lm, 99):.3f} | {lm.max():.2f} | {np.median(st):.3f} | "
            f"{np.percentile(st, 99):.3f} | {np.median(bt):.1f} | {np.max(bt):.1f} | "
            f"{max(ra):.3f} | {', '.join(f'{x:.3f}' for x in tr)} | {fb} |"
        )
    lines += [
        "",
        "Targets: step median <= 2 ms, p99 <= 20 ms, batch median <= 50 ms, "
        "T/T_min <= 1.03 for aligned starts. Default back end: the fastest row that meets them.",
    ]
    md = "\n".join(lines)
    print(md)
    write_section("level0", md)


if __name__ == "__main__":
    main()
