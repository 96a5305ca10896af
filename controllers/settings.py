"""Validated settings of Level 0 (pydantic at the edge; the hot loop reads plain floats)."""

from __future__ import annotations

import contextlib
import functools
import io
import re
import threading
from typing import Literal

import casadi as ca
from pydantic import BaseModel, ConfigDict, Field, field_validator

from controllers.dynamics import A_MAX, DELTA_MAX, DT

LmpcBackend = Literal["rti", "ipopt"]
QpSolver = Literal["qpoases", "osqp", "proxqp", "daqp"]
BatchSolver = Literal["ipopt", "fatrop"]
IpoptValue = float | int | str


_REDIRECT_LOCK = threading.Lock()


@functools.lru_cache(maxsize=64)
def ipopt_rejects(options: tuple[tuple[str, IpoptValue], ...]) -> str | None:
    """Why IPOPT rejects these options, None if it accepts them.

    Builds a one-variable ``nlpsol`` with the options as the batch OCP and the LMPC pass them
    (~3 ms; cached): CasADi checks the names and types and IPOPT the values when the solver
    is created, so a bad option fails here and not at the first solve of a run. IPOPT prints
    why it rejects a value; that text is captured (sys.stdout, briefly) for the message.
    """
    x = ca.SX.sym("x")
    opts = {"print_time": False, "ipopt.sb": "yes", **{f"ipopt.{k}": v for k, v in options}}
    said = io.StringIO()
    try:
        # one at a time: two overlapping redirects would leave sys.stdout on a dead buffer
        with _REDIRECT_LOCK, contextlib.redirect_stdout(said):
            ca.nlpsol("ipopt_options_check", "ipopt", {"x": x, "f": x**2}, opts)
    except RuntimeError as e:
        printed = [ln.strip() for ln in said.getvalue().splitlines() if ln.strip()]
        last = str(e).strip().splitlines()[-1]
        if printed:  # 'Setting: "-3" is not a valid setting for Option: max_iter. Check ...'
            return re.sub(r"^Setting: |\. Check the option documentation\.$", "", printed[0])
        return re.sub(r"^\S+:\d+: ", "", last)  # '.../ipopt_interface.cpp:320: No such ...'

    return None


class Level0Settings(BaseModel):
    """Settings of SA0 and DM0. Every field is documented; defaults are the benchmarked choice."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    dt: float = Field(
        DT, gt=0, description="Euler sampling time of m̂0 and of the control loop [s]."
    )
    a_max: float = Field(A_MAX, gt=0, description="|a| bound of eq. (CTcons) [m/s²].")
    delta_max: float = Field(DELTA_MAX, gt=0, description="|δ| bound of eq. (CTcons) [rad/s].")
    alpha_prior: float | None = Field(
        None,
        gt=0,
        description="SA0 prior α̂ on an edge before any traversal data; unset: the highest α "
        "the plant can have (the world's alpha_max in the engine, 0.5 for a lone vehicle).",
    )
    horizon: int = Field(10, ge=2, le=60, description="LMPC horizon N [steps].")
    ss_trajectories: int = Field(
        3,
        ge=1,
        le=10,
        description="Trajectories the local safe set draws from each step: this traversal's "
        "batch plan, the latest closed-loop trajectory and the fastest earlier ones.",
    )
    ss_points: int = Field(
        4, ge=2, le=20, description="Consecutive safe-set points taken from each trajectory."
    )
    ss_memory: int = Field(
        20, ge=1, description="Closed-loop trajectories kept per edge (the latest and fastest)."
    )
    node_tolerance: float = Field(
        0.2, gt=0, description="Arrival: distance to the goal node at most this [m] ..."
    )
    stop_speed: float = Field(0.05, gt=0, description="... and speed at most this [m/s].")
    goal_weight: float = Field(
        0.02,
        ge=0,
        description="Weight of Σ_t (L − z_t), the along-track distance to go over the horizon, "
        "in the LMPC cost; breaks the tie of the constant stage cost h once the node is inside "
        "the horizon [1/m].",
    )
    accel_weight: float = Field(
        1e-4,
        ge=0,
        description="Weight of Σ a_t² in the LMPC cost: a regulariser only; at 1e-3 it outweighed "
        "the goal term at low speed (braking early and gently, V_max ≤ 4 m/s: 1.05 × T_min) and "
        "broke ties between equally fast plans differently each traversal (executed time "
        "6.7, 6.8, 6.7 s with α fixed).",
    )
    steer_weight: float = Field(
        0.05,
        ge=0,
        description="Weight of Σ δ_t² in the LMPC cost; the Gauss-Newton QP drops the curvature "
        "of cos θ, so without it steering looks free to first order and the RTI wobbles.",
    )
    terminal_slack_weight: float = Field(
        1e4, gt=0, description="ρ of the stiff slack on the terminal position [1/m²]."
    )
    soc_slack_weight: float = Field(
        100.0,
        gt=0,
        description="w_ε of the exact-penalty slack ε of eq. (lmpcss_soc) [1/SOC-%]; above any "
        "multiplier of that row, so ε > 0 only when the SOC row cannot hold (true α > α̂).",
    )
    hessian_regularisation: float = Field(
        1e-6, gt=0, description="Added to the diagonal of the Gauss-Newton Hessian of the QP."
    )
    backend: LmpcBackend = Field(
        "rti",
        description="LMPC back end: 'rti' = real-time-iteration SQP (Gauss-Newton QPs) or "
        "'ipopt' = the same NLP solved to convergence every step.",
    )
    qp_solver: QpSolver = Field(
        "daqp",
        description="QP solver of the 'rti' back end; 'daqp' (the default, the daqp "
        "package) hot-starts each QP from the previous step's active set, qpOASES solving "
        "what it fails; 'qpoases' alone (the fused CasADi call) was the default before.",
    )
    rti_iterations: int = Field(1, ge=1, le=20, description="SQP iterations per control step.")
    rti_first_iterations: int = Field(
        8, ge=1, le=50, description="SQP iterations at the first step of an edge (cold start)."
    )
    ipopt_options: dict[str, IpoptValue] = Field(
        default_factory=lambda: dict[str, IpoptValue](print_level=0, tol=1e-6, max_iter=200),
        description="Options passed to IPOPT (as 'ipopt.<name>') for the batch OCP and LMPC; "
        "checked by IPOPT when the settings are validated (unknown names, bad values).",
    )
    batch_solver: BatchSolver = Field(
        "fatrop",
        description="NLP solver of the batch OCP: 'ipopt' (general sparse interior point) or "
        "'fatrop' (structure-exploiting, the problem stage by stage; bench/bench_level0.py "
        "compares them).",
    )
    batch_cache: bool = Field(
        True,
        description="Reuse a batch plan solved at an earlier departure of the same edge from "
        "nearly the same pose when, its SOC re-simulated with today's α̂, it meets SOC_ref "
        "(controllers/plan_cache.py); the z, y, θ, v of the plan do not depend on α.",
    )
    batch_cache_heading: float = Field(
        0.01, gt=0, description="A cached plan's start heading within this of the vehicle's [rad]."
    )
    batch_cache_offset: float = Field(
        0.2, gt=0, description="A cached plan's start position within this of the vehicle's [m]."
    )
    batch_intervals: tuple[int, ...] = Field(
        (25, 50, 100, 200),
        description="Interval counts M of the free-final-time batch OCP; the smallest with "
        "T_guess / M <= batch_max_interval is used (each size is built once).",
    )
    batch_max_interval: float = Field(
        0.2, gt=0, description="Largest interval T/M of the batch OCP before a finer M is used [s]."
    )
    max_steps: int = Field(
        5000, ge=10, description="Safety cap on control steps of one traversal (experiments)."
    )

    @field_validator("ipopt_options")
    @classmethod
    def _check_ipopt_options(cls, options: dict[str, IpoptValue]) -> dict[str, IpoptValue]:
        reason = ipopt_rejects(tuple(sorted(options.items())))
        if reason is None:
            return options
        for name in options:  # rejected: name the culprit if one alone is
            alone = ipopt_rejects(((name, options[name]),))
            if alone is not None:
                raise ValueError(f"IPOPT rejects {name} = {options[name]!r}: {alone}")
        raise ValueError(f"IPOPT rejects them: {reason}")

    @field_validator("batch_intervals")
    @classmethod
    def _check_batch_intervals(cls, ms: tuple[int, ...]) -> tuple[int, ...]:
        # a field validator, so the error's location names the field itself
        if not ms or any(m < 5 for m in ms):
            raise ValueError("need at least one interval count, each >= 5")
        if list(ms) != sorted(ms):
            raise ValueError("must be increasing")
        return ms

    @property
    def ss_size(self) -> int:
        """K, the number of safe-set points in the LMPC terminal convex hull."""
        return self.ss_trajectories * self.ss_points
