"""How many customers the generated worlds leave beyond reach, and what conditioning costs.

For each preset, over seeds 0..SEEDS-1: the unconditioned world (the default) and its
customers unservable under the priors (``sim.world.unreachable_customers``), then the world
with ``resample_unreachable`` and the draw it took. World generation and the reach search
(planners.reach) only, no engine runs (~10 s of CPU for both presets over 50 seeds, nearly
all of it the paper preset's redraws). Quoted in docs/world.md, *Worlds with every customer
reachable*.

Run: .venv/bin/python -m bench.world_reach [SEEDS] [PRESET ...]   (default: 50 paper small)
"""

from __future__ import annotations

import statistics
import sys
import time
from collections import Counter

import numpy as np

from sim.presets import preset
from sim.world import NodeKind, World, generate_world, unreachable_customers


def _spread(world: World) -> tuple[float, float]:
    """Mean distance of a customer to its nearest depot or charger, and of the depot to the
    grid centre [m]: how far a conditioned layout departs from the uniform one."""
    d = world.distances
    hubs = [0, *world.nodes_of(NodeKind.CHARGER)]
    near = d[np.ix_(world.nodes_of(NodeKind.CUSTOMER), hubs)].min(axis=1)
    centre = float(np.hypot(*(world.positions[0] - world.config.grid_size / 2)))
    return float(near.mean()), centre


def report(name: str, seeds: int) -> None:
    """Print the figures of one preset over seeds 0..seeds-1."""
    t0 = time.perf_counter()
    cfg = preset(name).world
    plain = [generate_world(cfg, s) for s in range(seeds)]
    counts = [len(unreachable_customers(w)) for w in plain]
    conditioned = cfg.model_copy(update={"resample_unreachable": True})
    worlds: list[World] = []
    capped: list[int] = []
    for s in range(seeds):
        try:
            world = generate_world(conditioned, s)
        except ValueError:
            capped.append(s)
            continue
        assert not unreachable_customers(world)
        worlds.append(world)
    draws = [w.draw for w in worlds]
    redrawn = [d for d in draws if d > 0]
    hist = ", ".join(f"{k}: {v}" for k, v in sorted(Counter(counts).items()))
    print(
        f"preset {name}: {cfg.n_customers} customers, {cfg.n_chargers} chargers, "
        f"grid {cfg.grid_size:g} m, limit {cfg.time_limit:g} s, seeds 0-{seeds - 1}"
    )
    print(f"  worlds with >= 1 unreachable customer: {sum(c > 0 for c in counts)} of {seeds}")
    print(
        f"  unreachable customers per world: mean {statistics.mean(counts):.2f}, "
        f"median {statistics.median(counts):g}, max {max(counts)}"
    )
    print(f"  distribution (unreachable: worlds): {hist}")
    print(
        f"  resample_unreachable (cap {conditioned.resample_attempts} draws): "
        f"{len(worlds)} worlds, {len(redrawn)} redrawn, {len(capped)} over the cap {capped}"
    )
    if redrawn:
        print(
            f"  draw used by the redrawn worlds: mean {statistics.mean(redrawn):.1f}, "
            f"median {statistics.median(redrawn):g}, max {max(redrawn)}; "
            f"{sum(d >= 200 for d in draws)} need more than 200 draws"
        )
    if worlds:
        print(f"  accepted draws: 1 in {(sum(draws) + len(draws)) / len(draws):.1f}")
        for label, ws in (("unconditioned", plain), ("conditioned", worlds)):
            near, centre = (statistics.mean(x) for x in zip(*map(_spread, ws), strict=True))
            print(
                f"  {label}: customer to nearest depot/charger {near:.1f} m, "
                f"depot to grid centre {centre:.1f} m (means)"
            )
    print(f"  ({time.perf_counter() - t0:.1f} s)")


def main(argv: list[str]) -> None:
    seeds = int(argv[0]) if argv else 50
    for name in argv[1:] or ["paper", "small"]:
        report(name, seeds)


if __name__ == "__main__":
    main(sys.argv[1:])
