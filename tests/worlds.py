"""The small worlds the tests run on, named once (shared, never copied into a test file).

``TINY_WORLD``: 4 customers and 1 charger on a 100 m grid with a 300 s day; a day takes well
under a second and seed 1 drives some edges on several days, so a few days show learning.
It overrides the ``small`` preset's world (or the defaults) wherever a test needs a run.
"""

from __future__ import annotations

from typing import Any

TINY_WORLD: dict[str, Any] = {
    "n_customers": 4,
    "n_chargers": 1,
    "grid_size": 100.0,
    "time_limit": 300.0,
}
# The same world as an API run: the small preset (its 1 charger) on TINY_WORLD, seed 1
TINY_RUN: dict[str, Any] = {"preset": "small", "seed": 1, "config": {"world": TINY_WORLD}}
