"""Cheap calibration surrogate of the paper run: Level 1 + eq. (pe), no Level 0 solves.

Each day DM1 plans from SA1's bounds; every planned edge is "driven" with energy α_ij(day)
times a path longer than the line by a length growing with the turn at departure (as Level
0's), and the bang-bang minimum time d/V + V/a plus a turn share; chargers follow the
world's charging rule (planners.charging); a stretch whose energy exceeds the SOC strands
the vehicle. Used to scan the world's free choices before confirming with the real engine
(`hierctl study`). Not a substitute for the engine: times and failures are approximate.

Run: .venv/bin/python -m bench.calibrate_surrogate GRID LIMIT [SEEDS] [KEY=VALUE ...]
(further WorldConfig overrides, e.g. reserve=1 energy_prior_factor=1.0 charging=plan_time)
"""

from __future__ import annotations

import math
import sys
from concurrent.futures import ProcessPoolExecutor

from controllers.batch import analytic_min_time
from controllers.dynamics import A_MAX, DELTA_MAX, wrap_angle
from planners.charging import charge_at
from planners.dm1 import DecisionMaker1
from planners.sa1 import SituationalAwareness1
from planners.settings import Level1Settings
from sim.engine import planning_problem
from sim.findings import CHECKS, RunOutline, paper_findings
from sim.world import WorldConfig, generate_world


def edge_time(d: float, v: float, turn: float) -> float:
    """Bang-bang minimum time of a straight edge (Level 0's own, at its default input
    bounds) plus part of the turn (overlaps the start)."""
    return analytic_min_time(d, v, A_MAX) + 0.4 * abs(turn) / DELTA_MAX + 0.2


def simulate(cfg: WorldConfig, seed: int, p_e: float, days: int = 20) -> list[dict]:
    world = generate_world(cfg, seed)
    t_lo, t_hi, e_lo, e_hi = world.prior_bounds()
    problem = planning_problem(world)
    settings = Level1Settings(p_e=p_e)
    sa1 = SituationalAwareness1(world.n_nodes, (t_lo, t_hi), (e_lo, e_hi), settings)
    dm1 = DecisionMaker1(settings)
    pos, dist = world.positions, world.distances
    out = []
    for day in range(1, days + 1):
        alpha = world.alpha_for_day(day)
        fleet = dm1.plan(problem, sa1.model())
        rec = {"planned": [len(p.served) for p in fleet.plans], "strand": False}
        for p in fleet.plans:
            soc, heading = cfg.battery, 0.0
            for a, b in zip(p.stops[:-1], p.stops[1:], strict=True):
                soc = charge_at(a, soc, cfg.charge_rate, cfg.battery, cfg.charging)[1]
                h = math.atan2(pos[b.node, 1] - pos[a.node, 1], pos[b.node, 0] - pos[a.node, 0])
                turn = wrap_angle(h - heading)
                heading = h
                # Level 0 turns partly while moving: its path is longer than the line by a
                # length growing with the turn (engine, 150 m grid: median 0.7 m at a turn of
                # 1.5-2 rad, 1.8 m at 2-2.5, 3.4 m at 2.5-π; max 4.9 m)
                path = dist[a.node, b.node] + 4.5 * (abs(turn) / math.pi) ** 3
                e = alpha[a.node, b.node] * path
                if e >= soc:
                    rec["strand"] = True
                    break
                soc -= e
                t = edge_time(dist[a.node, b.node], world.v_limit[a.node, b.node], turn)
                sa1.add_sample(a.node, b.node, t, e)
        out.append(rec)
    return out


def _summary(args: tuple[dict, int, float]) -> RunOutline:
    """What the checks of sim.findings read, from a surrogate run."""
    overrides, seed, p_e = args
    days = simulate(WorldConfig.model_validate(overrides), seed, p_e)
    return RunOutline(
        planned=[sum(d["planned"]) for d in days],
        day1=days[0]["planned"],
        strands=[int(d["strand"]) for d in days],
        failures=[int(d["strand"]) for d in days],  # the surrogate models strands only
    )


def main() -> None:
    grid, limit = float(sys.argv[1]), float(sys.argv[2])
    seeds = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    extra = dict(arg.split("=", 1) for arg in sys.argv[4:])
    overrides = {"grid_size": grid, "time_limit": limit, **extra}
    WorldConfig.model_validate(overrides)  # a bad override fails here, before the pool starts
    tasks = [(overrides, s, p_e) for s in range(seeds) for p_e in (0.95, 0.5)]
    with ProcessPoolExecutor(2) as ex:
        outs = list(ex.map(_summary, tasks))
    checks = [c for c in CHECKS if c != "ondiv"]  # on_divergence is not modelled here
    passed = dict.fromkeys(checks, 0)
    for s in range(seeds):
        a, b = outs[2 * s : 2 * s + 2]
        e = paper_findings(a, b).passed
        for c in checks:
            passed[c] += bool(e[c])
        marks = " ".join(f"{c}{'+' if e[c] else '-'}" for c in checks)
        print(f"seed {s}: 0.95 {list(a.planned)}  0.5 {list(b.planned)} first strand "
              f"{b.first_strand}  {marks}")  # fmt: skip
    print(f"{overrides}: seeds passing " + ", ".join(f"{c} {passed[c]}/{seeds}" for c in checks))


if __name__ == "__main__":
    main()
