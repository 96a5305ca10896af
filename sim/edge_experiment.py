"""Drive one edge repeatedly with Level 0 on the true plant (the paper's Fig. 5 experiment)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.agent import Level0Agent
from controllers.batch import analytic_min_time
from controllers.dynamics import SOC, Constraints
from controllers.settings import Level0Settings
from controllers.signals import EdgeTrajectory
from sim.drive import drive_steps
from sim.plant import Plant


@dataclass(frozen=True)
class EdgeExperimentConfig:
    length: float = 50.0
    heading: float = 0.0  # initial heading relative to the edge direction [rad]
    v_max: float = 8.0
    alpha: tuple[float, float] = (0.3, 0.3)  # true α drawn U(lo, hi) per iteration
    iterations: int = 6
    soc_start: float = 100.0
    soc_ref: float = 50.0
    time_budget: float | None = None
    seed: int = 0
    settings: Level0Settings = field(default_factory=Level0Settings)

    def __post_init__(self) -> None:
        lo, hi = self.alpha
        finite = all(math.isfinite(v) for v in (lo, hi))
        positive = "must be a positive finite number"
        checks = [
            (math.isfinite(self.length) and self.length > 0, "length", positive),
            (abs(self.heading) <= math.pi, "heading", "must be in [-π, π]"),
            (math.isfinite(self.v_max) and self.v_max > 0, "v_max", positive),
            (finite and 0 <= lo <= hi, "alpha", "need finite rates 0 <= low <= high"),
            (self.iterations >= 1, "iterations", "must be >= 1"),
            (0 <= self.soc_start <= 100, "soc_start", "must be in [0, 100]"),
            (0 <= self.soc_ref <= self.soc_start, "soc_ref", "need 0 <= soc_ref <= soc_start"),
            (
                self.time_budget is None
                or (math.isfinite(self.time_budget) and self.time_budget > 0),
                "time_budget",
                f"{positive} of seconds (or none)",
            ),
            (self.seed >= 0, "seed", "must be >= 0"),
        ]
        for ok, name, why in checks:
            if not ok:
                raise EdgeConfigError(name, why)
        # an edge that cannot be driven within the step cap cannot be arrived at; its batch
        # plan alone would need ceil(T/dt) steps (memory error for a huge length)
        st = self.settings
        t_min, cap = self.analytic_min_time, st.max_steps * st.dt
        if t_min > cap:
            raise EdgeConfigError(
                "reach",
                f"{self.length:g} m at V_max {self.v_max:g} m/s take at least {t_min:.4g} s, "
                f"beyond the {cap:g} s step cap of a traversal",
            )

    @classmethod
    def with_level0(cls, level0: Mapping[str, Any], **fields: Any) -> EdgeExperimentConfig:
        """The experiment with Level 0 settings from plain fields (validated here: the CLI
        builds it without knowing the controller's settings class)."""
        return cls(settings=Level0Settings(**level0), **fields)

    @property
    def analytic_min_time(self) -> float:
        """Straight-line bang-bang minimum time of the edge from rest to rest."""
        return analytic_min_time(self.length, self.v_max, self.settings.a_max)


class EdgeConfigError(ValueError):
    """A bad field of :class:`EdgeExperimentConfig`; ``field`` names it (for the CLI)."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field, self.reason = field, reason


def run_edge_experiment(
    cfg: EdgeExperimentConfig, agent: Level0Agent | None = None
) -> dict[str, Any]:
    """Returns plain data: {"iterations": [...], "config": {...}, "analytic_min_time": T}."""
    rng = np.random.default_rng(cfg.seed)
    agent = agent or Level0Agent(cfg.settings)
    s = agent.settings
    goal = (cfg.length, 0.0)
    out = []
    for r in range(cfg.iterations):
        alpha = float(rng.uniform(*cfg.alpha))
        plant = Plant(alpha, Constraints(cfg.v_max, s.a_max, s.delta_max), s.dt)
        x = np.array([0.0, 0.0, cfg.heading, 0.0, cfg.soc_start])
        alpha_hat = agent.sa0.alpha_hat("edge")
        plan = agent.begin_edge("edge", x, goal, cfg.soc_ref, cfg.v_max, cfg.time_budget)
        xs, us, ms, arr_step, arr_soc = [x], [], [], [], []
        stranded = False
        # the engine's loop (sim/drive.py), here capped at max_steps
        for step in itertools.islice(drive_steps(agent, plant, x), s.max_steps):
            ms.append(step.step_s * 1e3)
            arr_step.append(step.pi0.arrival_step)
            arr_soc.append(step.pi0.soc_arrival)
            x = step.x
            xs.append(x)
            us.append(step.u)
            if x[SOC] <= 0.0:  # an empty battery strands the vehicle here, as in the engine
                stranded = True
                break
        states, inputs = np.array(xs), np.array(us).reshape(-1, 2)
        arrived = not stranded and agent.is_arrived(x)
        counters = agent.dm0.counters
        agent.finish_traversal(EdgeTrajectory(states, inputs), stranded)  # as the engine does
        n = inputs.shape[0]
        out.append(
            {
                "iteration": r + 1,
                "alpha_true": alpha,
                "alpha_hat": alpha_hat,
                "arrived": bool(arrived),
                "stranded": stranded,
                "executed_time": n * s.dt,
                "executed_energy": float(cfg.soc_start - states[-1, 4]),
                "planned_time": plan.planned_time,
                "planned_energy": float(cfg.soc_start - plan.soc_arrival),
                "batch_time_continuous": plan.time_continuous,
                "batch_solve_ms": plan.solve_ms,
                "soc_arrival": float(states[-1, 4]),
                "soc_ref": cfg.soc_ref,
                "deadline_violated": plan.deadline_violated,
                # SOC_ref not met by the plan: out of reach under α̂, or no plan at all (the
                # batch plan of a failed solve is the guess, its arrival SOC meaningless)
                "soc_violated": bool(plan.soc_violated or plan.solver_failed),
                "batch_solver_failed": plan.solver_failed,
                "soc_relaxed": plan.soc_relaxed,
                "solve_ms_median": float(np.median(ms)) if ms else 0.0,
                "solve_ms_p99": float(np.percentile(ms, 99)) if ms else 0.0,
                "solve_ms_max": float(np.max(ms)) if ms else 0.0,
                "fallbacks": counters.total,
                "step_ms": ms,  # wall time of every Level 0 step (SA0/DM0 + LMPC solve)
                "lmpc_ms": list(agent.dm0.solve_ms),  # the LMPC solve alone
                "solver_failures": counters.failures,
                "trace": {
                    "t": (np.arange(n + 1) * s.dt).round(6).tolist(),
                    "z": states[:, 0].tolist(),
                    "y": states[:, 1].tolist(),
                    "theta": states[:, 2].tolist(),
                    "v": states[:, 3].tolist(),
                    "soc": states[:, 4].tolist(),
                    "a": inputs[:, 0].tolist(),
                    "delta": inputs[:, 1].tolist(),
                    "planned_t": (np.arange(plan.steps + 1) * s.dt).round(6).tolist(),
                    "planned_soc": plan.states[:, 4].tolist(),
                    "planned_arrival_time": (np.array(arr_step) * s.dt).tolist(),
                    "planned_arrival_soc": arr_soc,
                },
            }
        )
    t_min = analytic_min_time(cfg.length, cfg.v_max, s.a_max)
    config = {
        "length": cfg.length,
        "heading": cfg.heading,
        "v_max": cfg.v_max,
        "alpha": list(cfg.alpha),
        "iterations": cfg.iterations,
        "soc_start": cfg.soc_start,
        "soc_ref": cfg.soc_ref,
        "time_budget": cfg.time_budget,
        "seed": cfg.seed,
        "settings": s.model_dump(mode="json"),
    }
    return {"iterations": out, "config": config, "analytic_min_time": t_min}
