"""Signals of Level 0 (Sec. III) that cross the engine's interface: the batch plan, π0 of
every step, the fallback counters and the executed trajectory. Plain dataclasses and numpy
arrays, because the engine passes them every step. ô0 = x̂0 is the measured state itself (a
full, noise-free observation) and m̂0 the Euler model with SA0's α̂ (``alpha_hat``), so they
need no type of their own."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.frame import EdgeFrame


@dataclass(frozen=True, slots=True)
class BatchPlan:
    """Solution of the batch problem (eqs. llocgen, batch) on the dt grid, world frame.

    ``states`` has K+1 rows, ``inputs`` K rows; ``time_continuous`` is the free final time T*
    of the OCP, ``steps`` = K = ceil(T*/dt) the same trajectory resampled on the dt grid.
    """

    states: np.ndarray
    inputs: np.ndarray
    time_continuous: float
    steps: int
    dt: float
    soc_arrival: float
    deadline_violated: bool
    soc_violated: bool
    solver_failed: bool
    solve_ms: float
    intervals: int
    # solved without SOC_T >= SOC_ref: out of reach, or the solve with that row failed
    soc_relaxed: bool = False
    # the chosen back end (fatrop) failed and IPOPT solved the problem instead
    solver_fallback: bool = False
    # reused from DM0's plan cache (an earlier departure from nearly this pose), not solved
    cached: bool = False

    @property
    def planned_time(self) -> float:
        return self.steps * self.dt


@dataclass(slots=True)
class FallbackCounters:
    """How often DM0 could not use a fresh LMPC solution (never a crash)."""

    failures: int = 0
    shifted: int = 0
    batch: int = 0
    replans: int = 0  # batch plans solved again mid-edge (the old one ended off the node)

    @property
    def total(self) -> int:
        return self.shifted + self.batch


@dataclass(frozen=True, slots=True)
class Plan0:
    """π0(k) of eq. (lowlevelpi0): the N-step LMPC inputs followed by the stored inputs beyond x̄.

    Built every control step, so it only holds references: the head is the LMPC solution, the
    tail a slice of the stored safe-set trajectory that carries the largest λ (edge frame).
    ``inputs()`` / ``states()`` materialise the whole plan (world frame) on request, e.g. to
    compare planned and executed traces.
    """

    k: int
    source: str  # "lmpc", "shifted" or "batch"
    head_inputs: np.ndarray  # (n, 2)
    head_states: np.ndarray  # (n+1, 5), edge frame
    tail_inputs: np.ndarray  # (m, 2)
    tail_states: np.ndarray  # (m+1, 5), edge frame, soc column = SOC needed
    tail_dist: np.ndarray  # (m+1,) Σ v dt still to go along the tail
    alpha_hat: float
    frame: EdgeFrame
    arrival_step: int
    soc_arrival: float

    def inputs(self) -> np.ndarray:
        return np.vstack([self.head_inputs, self.tail_inputs])

    def states(self) -> np.ndarray:
        """Planned states (world frame); the tail's SOC is forecast with α̂ from SOC_{k+N}."""
        tail = self.tail_states.copy()
        soc_n = self.head_states[-1, 4]
        tail[:, 4] = soc_n - self.alpha_hat * (self.tail_dist[0] - self.tail_dist)
        return self.frame.to_world(np.vstack([self.head_states, tail[1:]]))


@dataclass(frozen=True, slots=True)
class EdgeTrajectory:
    """The executed trajectory of one traversal (world frame): n+1 states, n inputs."""

    states: np.ndarray
    inputs: np.ndarray
