"""A `POST /plan` body for tests and benchmarks: a seeded random complete graph."""

from __future__ import annotations

import numpy as np


def plan_graph(n_customers: int, fleet_size: int = 2, time_limit: float = 300.0) -> dict:
    """Depot, ``n_customers`` customers and one charger at seeded random positions on a 100 m
    square; every pair of nodes an edge (time d/5 + 2 s, energy 0.4 d)."""
    rng = np.random.default_rng(3)
    kinds = ["depot"] + ["customer"] * n_customers + ["charger"]
    pos = rng.uniform(0, 100, size=(len(kinds), 2))
    edges = []
    for i in range(len(kinds)):
        for j in range(i + 1, len(kinds)):
            d = float(np.hypot(*(pos[i] - pos[j])))
            edges.append({"i": i, "j": j, "time": d / 5 + 2, "energy": 0.4 * d})
    return {
        "nodes": [{"kind": k} for k in kinds],
        "edges": edges,
        "fleet_size": fleet_size,
        "time_limit": time_limit,
    }
