import numpy as np

from controllers.safe_set import SafeSet, StoredTrajectory


def _traj(n: int, speed: float, rng: np.random.Generator) -> StoredTrajectory:
    states = np.zeros((n + 1, 5))
    states[:, 0] = np.cumsum(np.r_[0.0, rng.uniform(0.5, 1.5, n)]) * speed
    states[:, 1:4] = rng.normal(size=(n + 1, 3)) * 0.1
    states[:, 4] = 90.0
    return StoredTrajectory(states, rng.normal(size=(n, 2)))


def _local_reference(ss: SafeSet, query: np.ndarray, points: int, weights: np.ndarray):
    """The per-trajectory selection the stacked one replaced."""
    rows, vals, ids = [], [], []
    for j, a in enumerate(ss.active):
        d = ((a.states[:, :4] - query[:4]) ** 2 * weights).sum(axis=1)
        i = int(np.argmin(d))
        lo = min(max(i - 1, 0), a.states.shape[0] - points)
        rows.append(a.states[lo : lo + points])
        vals.append(a.value[lo : lo + points])
        ids += [(j, lo + q) for q in range(points)]
    return np.vstack(rows), np.concatenate(vals), ids


def test_local_selection_equals_the_per_trajectory_reference() -> None:
    rng = np.random.default_rng(3)
    ss = SafeSet()
    for n in (40, 33, 57):
        ss.add(_traj(n, 1.0, rng))
    ss.prepare(_traj(45, 1.1, rng), 3, 14, 20.0, 0.3, 0.1)
    weights = np.array([1.0, 2.0, 0.5, 1.0])
    for z in np.linspace(-5.0, 80.0, 60):
        q = np.array([z, 0.05, 0.0, 1.0, 50.0])
        got, ref = ss.local(q, 4, weights), _local_reference(ss, q, 4, weights)
        assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
        assert [SafeSet.column(got[2], c, 4) for c in range(got[0].shape[0])] == ref[2]
        want = ((ref[0][:, :4] - q[:4]) ** 2 * weights).sum(axis=1)
        assert np.array_equal(ss.local_dist, want)  # the same bits as a row sum
