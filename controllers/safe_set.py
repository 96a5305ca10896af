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
        return int(self.inputs.shape[0])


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
        self._starts = np.zeros(0, dtype=np.intp)  # first row of each in the stack
        self._lens = np.zeros(0, dtype=np.intp)  # rows of each
        self._nn = np.zeros((0, 4))
        self._states = np.zeros((0, 5))
        self._value = np.zeros(0)
        # the distances scattered into one row per trajectory (padded with inf), so one
        # argmin finds every trajectory's nearest point
        self._by_traj = np.zeros((0, 0))
        self._scatter = np.zeros(0, dtype=np.intp)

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
        lens = np.array([a.states.shape[0] for a in self._active], dtype=np.intp)
        self._starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.intp)
        self._lens = lens
        self._states = np.vstack([a.states for a in self._active])
        self._nn = np.ascontiguousarray(self._states[:, :4])
        self._value = np.concatenate([a.value for a in self._active])
        width = int(lens.max())
        self._by_traj = np.full((len(lens), width), np.inf)
        self._scatter = np.concatenate(
            [j * width + np.arange(n, dtype=np.intp) for j, n in enumerate(lens)]
        )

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
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K = n_traj × points nearest consecutive points around the query (the terminal state
        predicted at the previous step): for each trajectory the nearest point, one before it
        and points-2 after it. Returns (S (K, 5), V (K,), lo (n_traj,)): column c of S is
        point lo[j] + c mod points of trajectory j = c // points (see :meth:`column`)."""
        d = ((self._nn - query[:4]) ** 2 * weights).sum(axis=1)
        self._by_traj.flat[self._scatter] = d
        # argmin takes the first of equal distances, as a per-trajectory argmin did
        nearest = self._by_traj.argmin(axis=1)
        lo = np.minimum(np.maximum(nearest - 1, 0), self._lens - points)
        rows = ((self._starts + lo)[:, None] + np.arange(points)).ravel()
        return self._states[rows], self._value[rows], lo

    @staticmethod
    def column(lo: np.ndarray, c: int, points: int) -> tuple[int, int]:
        """(trajectory, index in it) of column c of :meth:`local`'s S."""
        j, q = divmod(c, points)
        return j, int(lo[j]) + q
