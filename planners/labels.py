"""The exact router's label operations (planners/routing.py, its module doc): a served set's
labels moved on to one customer with the dominance test, a served set closed under moves to
chargers, and the labels that can close the tour.

A label is ``[t, E, h, node, parent label, alive, t + f(E), t + E/r]`` with
f(E) = max(0, E − B0)/r (see ``routing._Served``). The dominance test: L1 dominates L2 at
the same state when h1 ≥ h2 and (E1 ≤ E2 and t1 + f(E1) ≤ t2 + f(E2), or E1 > E2 and
t1 + E1/r ≤ t2 + E2/r).

One source, interpreted or compiled. These loops run ~10^5 times per group and take most of
Level 1's time, so :mod:`planners.native` compiles this module with Cython at first use, as
it stands (Cython's pure Python mode): the ``cython.*`` annotations make the loops' floats C
doubles when compiled and mean nothing when it is interpreted. The compiled module does the
same IEEE double operations in the same order (compiled without floating-point contraction),
so it returns the same labels, bit for bit (tests/planners/test_native.py).
"""

from __future__ import annotations

import itertools
from collections import deque
from typing import Any

import cython

EPS = 1e-9

Label = list[Any]

if not cython.compiled:

    def PyObject_GC_UnTrack(op: object) -> None:  # CPython's name (labels.pxd)
        """Interpreted: a no-op; the search pauses the collector instead (routing.py)."""


def _label(
    t: cython.double,
    e: cython.double,
    h: cython.double,
    node: cython.Py_ssize_t,
    parent: Label,
    ft: cython.double,
    te: cython.double,
) -> Label:
    """A new label, alive, out of the cyclic collector's lists when compiled (labels.pxd, which
    also makes this a C function of the build: a label's parent is older than it, so labels
    form no cycles)."""
    new = [t, e, h, node, parent, True, ft, te]
    PyObject_GC_UnTrack(new)
    return new


def extend(
    labels: list[Label],
    w: cython.Py_ssize_t,
    lr: cython.double,
    lt: cython.double,
    le: cython.double,
    tcol: list[float],
    ecol: list[float],
    b0: cython.double,
    inv_r: cython.double,
    avail: cython.double,
) -> tuple[int, list[Label]]:
    """Bucket (S + w, w): ``labels`` (of served set S) moved on to customer w, inserted in
    order; and the index of the label that gave its first (-1: empty).

    ``lr``, ``lt``, ``le``: w's lower bounds of the energy to a recharge (less EPS), of the
    time and of the energy home; ``tcol``/``ecol``: time and energy from each node to w."""
    t: cython.double
    e: cython.double
    h: cython.double
    de: cython.double
    h2: cython.double
    t2: cython.double
    e2: cython.double
    x: cython.double
    ft: cython.double
    te: cython.double
    oh: cython.double
    oe: cython.double
    of: cython.double
    ot: cython.double
    k: cython.Py_ssize_t
    v: cython.Py_ssize_t
    first: cython.Py_ssize_t = -1
    dead: cython.bint
    bucket: list[Label] = []
    for k in range(len(labels)):
        lab = labels[k]
        t, e, h, v = lab[0], lab[1], lab[2], lab[3]
        de = ecol[v]
        h2 = h - de
        if h2 < lr:
            continue
        t2 = t + tcol[v]
        e2 = e + de
        x = e2 + le
        if t2 + lt + ((x - b0) * inv_r if x > b0 else 0.0) > avail:
            continue
        ft = t2 + ((e2 - b0) * inv_r if e2 > b0 else 0.0)
        te = t2 + e2 * inv_r
        if first < 0:
            first = k
            bucket.append(_label(t2, e2, h2, w, lab, ft, te))
            continue
        # Dominance both ways in one pass over the bucket.
        dead = False
        for o in bucket:
            oh, oe, of, ot = o[2], o[1], o[6], o[7]
            if oh >= h2 and ((of <= ft) if oe <= e2 else (ot <= te)):
                if dead:  # a dominator after a victim (floats are not transitive): undo
                    for q in bucket:
                        q[5] = True
                break
            if h2 >= oh and ((ft <= of) if e2 <= oe else (te <= ot)):
                o[5] = False
                dead = True
        else:
            if dead:
                bucket[:] = [o for o in bucket if o[5]]
            bucket.append(_label(t2, e2, h2, w, lab, ft, te))
    return first, bucket


def close(
    buckets: dict[int, list[Label]],
    to_ch: dict[int, tuple[tuple[int, float, float, float, float], ...]],
    b0: cython.double,
    inv_r: cython.double,
    avail: cython.double,
    full: cython.double,
) -> None:
    """Close one served set's ``buckets`` under moves to chargers (they do not change the
    served set): label by label in FIFO order, skipping labels dominated meanwhile.
    Charger labels all have h = full, so dominance there leaves h out. ``to_ch[v]``: the
    moves from v, (charger, time, energy, its lower bounds of time and energy home)."""
    t: cython.double
    e: cython.double
    h: cython.double
    dt: cython.double
    de: cython.double
    lt: cython.double
    le: cython.double
    t2: cython.double
    e2: cython.double
    x: cython.double
    ft: cython.double
    te: cython.double
    oe: cython.double
    of: cython.double
    ot: cython.double
    eps: cython.double = EPS
    dead: cython.bint
    queue = deque(itertools.chain.from_iterable(buckets.values()))
    while queue:
        lab = queue.popleft()
        if not lab[5]:
            continue
        t, e, h = lab[0], lab[1], lab[2]
        for c, dt, de, lt, le in to_ch[lab[3]]:
            if de > h + eps:
                continue
            t2 = t + dt
            e2 = e + de
            x = e2 + le
            if t2 + lt + ((x - b0) * inv_r if x > b0 else 0.0) > avail:
                continue
            ft = t2 + ((e2 - b0) * inv_r if e2 > b0 else 0.0)
            te = t2 + e2 * inv_r
            bucket = buckets.get(c)
            if bucket is None:
                bucket = buckets[c] = []
            dead = False
            for o in bucket:
                oe, of, ot = o[1], o[6], o[7]
                if (of <= ft) if oe <= e2 else (ot <= te):
                    if dead:  # see extend
                        for q in bucket:
                            q[5] = True
                    break
                if (ft <= of) if e2 <= oe else (te <= ot):
                    o[5] = False
                    dead = True
            else:
                if dead:
                    bucket[:] = [o for o in bucket if o[5]]
                new = _label(t2, e2, full, c, lab, ft, te)
                bucket.append(new)
                queue.append(new)


def homes(
    labels: list[Label],
    home_t: list[float],
    home_e: list[float],
    b0: cython.double,
    inv_r: cython.double,
    avail: cython.double,
) -> tuple[list[Label], list[float]]:
    """The labels that can close the tour at the depot, in order, with their tour times
    (``home_t``/``home_e``: time and energy from each node to the depot)."""
    t: cython.double
    e: cython.double
    h: cython.double
    he: cython.double
    x: cython.double
    cost: cython.double
    eps: cython.double = EPS
    v: cython.Py_ssize_t
    home: list[Label] = []
    home_time: list[float] = []
    for lab in labels:
        t, e, h, v = lab[0], lab[1], lab[2], lab[3]
        he = home_e[v]
        if he <= h + eps:
            x = e + he
            cost = t + home_t[v] + ((x - b0) * inv_r if x > b0 else 0.0)
            if cost <= avail:
                home.append(lab)
                home_time.append(cost)
    return home, home_time
