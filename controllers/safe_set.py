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

_PAD = 1e150  # NN coordinate of the padding: its squared distance, ~1e300, is never nearest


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
        # The active trajectories side by side, padded to one width: the NN coordinates
        # transposed, (4, n_traj × width), so the weighted distance is four contiguous row
        # operations (numpy's sum over a short last axis costs ~25 µs a step, measured); the
        # padding lies _PAD away, so one argmin per row of (n_traj, width) finds each
        # trajectory's nearest point.
        self._nn_t = np.zeros((4, 0))
        self._sq = np.zeros((4, 0))  # scratch of the per-coordinate terms
        self._dist = np.zeros(0)  # the distances of the last query, (n_traj × width,)
        self._states = np.zeros((0, 5))  # (n_traj × width, 5)
        self._value = np.zeros(0)
        self._width = 0
        self._lens = np.zeros(0, dtype=np.intp)  # rows of each active trajectory
        self.local_dist = np.zeros(0)  # see local
        self._max_lo = np.zeros(0, dtype=np.intp)  # last window start of each trajectory
        self._window = np.zeros(0, dtype=np.intp)  # flat offsets of a window at lo = 0
        self._window_points = 0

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
        width = self._width = int(lens.max())
        rows = len(lens) * width
        self._states = np.zeros((rows, 5))
        self._value = np.zeros(rows)
        self._nn_t = np.full((4, rows), _PAD)
        for j, a in enumerate(self._active):
            at = slice(j * width, j * width + a.states.shape[0])
            self._states[at], self._value[at] = a.states, a.value
            self._nn_t[:, at] = a.states[:, :4].T
        self._sq = np.empty_like(self._nn_t)
        self._dist = np.empty(rows)
        self._lens = lens
        self._window_points = 0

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
        point lo[j] + c mod points of trajectory j = c // points (see :meth:`column`).
        ``local_dist`` keeps the K points' weighted distances to the query."""
        sq, d = self._sq, self._dist
        np.subtract(self._nn_t, query[:4, None], out=sq)
        np.multiply(sq, sq, out=sq)
        np.multiply(sq, weights[:, None], out=sq)
        # summed in the order of a row sum over (z, y, θ, v): the same bits as before
        np.add(sq[0], sq[1], out=d)
        np.add(d, sq[2], out=d)
        np.add(d, sq[3], out=d)
        if points != self._window_points:
            n_traj, self._window_points = len(self._lens), points
            self._max_lo = self._lens - points
            starts = np.repeat(np.arange(n_traj) * self._width, points)
            self._window = starts + np.tile(np.arange(points), n_traj)
        # argmin takes the first of equal distances, as a per-trajectory argmin did
        nearest = d.reshape(-1, self._width).argmin(axis=1)
        lo = np.minimum(np.maximum(nearest - 1, 0), self._max_lo)
        rows = self._window + np.repeat(lo, points)
        self.local_dist = d.take(rows)
        return self._states.take(rows, axis=0), self._value.take(rows), lo

    @staticmethod
    def column(lo: np.ndarray, c: int, points: int) -> tuple[int, int]:
        """(trajectory, index in it) of column c of :meth:`local`'s S."""
        j, q = divmod(c, points)
        return j, int(lo[j]) + q
