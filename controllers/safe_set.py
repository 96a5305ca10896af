"""SS^r and V^r of one edge (eq. batch and the LMPC of Rosolia & Borrelli), edge frame.

SS^r holds this traversal's batch trajectory and the closed-loop trajectories of earlier
traversals; every stored state carries V = steps-to-go to the node. Each trajectory ends with
copies of its final state (at the node, at rest, V = 0) so the terminal state can stay there.

The SOC of a stored point is relabelled at the start of every traversal as the SOC *needed*
there, SOC_ref + α̂ Σ_{j>=i} v_j dt (what the model m̂0 says the rest of that trajectory uses),
so eq. (lmpcss_soc), SOC_{k+N} >= SOC̄, keeps the predicted arrival SOC >= SOC_ref, and data
driven with another α or another starting SOC remain usable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.dynamics import SOC, V


@dataclass(frozen=True, slots=True)
class StoredTrajectory:
    """One trajectory of SS (edge frame): n+1 states, n inputs; steps = n."""

    states: np.ndarray
    inputs: np.ndarray

    @property
    def steps(self) -> int:
        return self.inputs.shape[0]


@dataclass(slots=True)
class _Active:
    """A trajectory prepared for one traversal: padded, with V and SOC-needed labels."""

    states: np.ndarray  # (n+1+pad, 5) soc column = SOC needed
    inputs: np.ndarray  # (n+pad, 2)
    value: np.ndarray  # steps-to-go
    dist_to_go: np.ndarray  # Σ_{j>=i} v_j dt


class SafeSet:
    """Sampled safe set of one edge."""

    def __init__(self, memory: int = 20) -> None:
        self.memory = memory
        self.length = 0.0  # edge length the stored trajectories were driven on [m]
        self.trajectories: list[StoredTrajectory] = []
        self._active: list[_Active] = []
        # the active trajectories stacked (one NN distance pass per step instead of one each)
        self._bounds: list[tuple[int, int]] = []  # [start, end) of each in the stack
        self._nn = np.zeros((0, 4))
        self._states = np.zeros((0, 5))
        self._value = np.zeros(0)

    def add(self, traj: StoredTrajectory) -> None:
        """SS^{r+1} = SS^r ∪ closed-loop trajectory r; keep the latest and the fastest."""
        self.trajectories.append(traj)
        if len(self.trajectories) > self.memory:
            latest = self.trajectories[-1]
            rest = sorted(self.trajectories[:-1], key=lambda t: t.steps)[: self.memory - 1]
            self.trajectories = [*rest, latest]

    def prepare(
        self,
        batch: StoredTrajectory,
        n_traj: int,
        pad: int,
        soc_ref: float,
        alpha_hat: float,
        dt: float,
    ) -> None:
        """Select the trajectories of this traversal: the batch plan, the latest closed-loop
        trajectory, then the fastest others; pad with the batch plan when there are fewer than
        ``n_traj``."""
        chosen = [batch]
        if self.trajectories:
            chosen.append(self.trajectories[-1])
            others = sorted(self.trajectories[:-1], key=lambda t: t.steps)
            chosen += others[: max(0, n_traj - 2)]
        while len(chosen) < n_traj:
            chosen.append(batch)
        self._active = [self._label(t, pad, soc_ref, alpha_hat, dt) for t in chosen[:n_traj]]
        ends = np.cumsum([a.states.shape[0] for a in self._active]).tolist()
        self._bounds = list(zip([0, *ends[:-1]], ends, strict=True))
        self._states = np.vstack([a.states for a in self._active])
        self._nn = np.ascontiguousarray(self._states[:, :4])
        self._value = np.concatenate([a.value for a in self._active])

    @staticmethod
    def _label(t: StoredTrajectory, pad: int, soc_ref: float, alpha: float, dt: float) -> _Active:
        states = np.vstack([t.states, np.repeat(t.states[-1:], pad, axis=0)])
        states[-pad:, V] = 0.0
        inputs = np.vstack([t.inputs, np.zeros((pad, 2))])
        n = t.steps
        value = np.maximum(n - np.arange(states.shape[0]), 0).astype(float)
        dv = np.concatenate([states[:-1, V] * dt, [0.0]])
        dist = np.cumsum(dv[::-1])[::-1]  # Σ_{j>=i} v_j dt
        states[:, SOC] = soc_ref + alpha * dist
        return _Active(states, inputs, value, dist)

    @property
    def active(self) -> list[_Active]:
        return self._active

    def local(
        self, query: np.ndarray, points: int, weights: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
        """K = n_traj × points nearest consecutive points around the query (the terminal state
        predicted at the previous step): for each trajectory the nearest point, one before it
        and points-2 after it. Returns (S (K, 5), V (K,), [(trajectory, index)] per column)."""
        d = ((self._nn - query[:4]) ** 2 * weights).sum(axis=1)
        off = self._bounds
        los = [min(max(int(d[a:b].argmin()) - 1, 0), b - a - points) for a, b in off]
        starts = np.array([a + lo for (a, _), lo in zip(off, los, strict=True)])
        rows = (starts[:, None] + np.arange(points)).ravel()
        ids = [(j, lo + q) for j, lo in enumerate(los) for q in range(points)]
        return self._states[rows], self._value[rows], ids
