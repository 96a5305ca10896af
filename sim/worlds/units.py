"""Units of the standard EVRP formats in the paper's model (docs/world.md, *Importers*).

The formats give distances in an abstract unit, an energy capacity Q and a consumption h
per unit of distance. The plant's battery is 100 SOC units and an edge costs α × path
length [m], α within [alpha_min, alpha_max]. One distance unit becomes ``metres_per_unit``
metres, chosen so that the instance's consumption is the world's worst rate alpha_max: a
full battery drives Q / h units at the worst α, exactly as in the instance, and less than
that on a day with a lower α.
"""

from __future__ import annotations

from sim.world import WorldConfig

DEFAULTS = WorldConfig()


def metres_per_unit(capacity: float, consumption: float, alpha_max: float) -> float:
    """Metres per distance unit: h [Q/unit] → alpha_max [SOC/m] with Q → battery 100."""
    return 100.0 * consumption / (capacity * alpha_max)


def mean_speed(config: WorldConfig = DEFAULTS) -> float:
    """The mean speed limit of a drawn edge [m/s]: the unit of time conversion."""
    return (config.v_min + config.v_max) / 2
