"""The figures on a real small run: files written, Fig. 5's stand-in edge when the focus
edge was not driven."""

from __future__ import annotations

from collections import Counter

import pytest

from sim.engine import run
from sim.figures import edge_soc
from sim.presets import preset
from sim.results import to_dict


@pytest.fixture(scope="module")
def data():
    return to_dict(run(preset("small").with_overrides(days=2, seed=0)))


def test_the_stand_in_is_the_most_driven_edge_out_of_the_depot(data) -> None:
    counts = Counter(
        (tr["from_node"], tr["to_node"])
        for d in data["days"]
        for v in d["vehicles"]
        for tr in v["traversals"]
    )
    edge = edge_soc.most_driven(data)
    assert edge is not None and edge[0] == 0
    assert counts[edge] == max(n for (i, _), n in counts.items() if i == 0)


def test_fig5_on_an_edge_never_driven_shows_the_stand_in(data, tmp_path) -> None:
    driven = {
        (tr["from_node"], tr["to_node"])
        for d in data["days"]
        for v in d["vehicles"]
        for tr in v["traversals"]
    }
    n = len(data["world"]["kinds"])
    idle = next((i, j) for i in range(n) for j in range(n) if i != j and (i, j) not in driven)
    assert edge_soc.traversals_of(data, idle) == []
    assert edge_soc.shown_edge(data, idle) == edge_soc.most_driven(data)
    some = sorted(driven)[0]
    assert edge_soc.shown_edge(data, some) == some  # a driven edge is shown as asked
    out = edge_soc.plot(data, tmp_path / "f5.png", edge=idle)
    assert out.stat().st_size > 1000


def test_the_small_presets_focus_edge_is_driven_so_fig5_shows_it(data) -> None:
    focus = tuple(data["config"]["focus_edge"])
    assert edge_soc.traversals_of(data, focus)  # Fig. 5 needs no stand-in on the default seed
    assert edge_soc.shown_edge(data, focus) == focus


def test_fig3_puts_the_labels_of_close_nodes_apart() -> None:
    import numpy as np

    from sim.figures.routes import _label_offset

    pos = np.array([[0.0, 0.0], [100.0, 50.0], [101.0, 50.0]])  # a charger next to a customer
    a, b = np.array(_label_offset(pos, 1)), np.array(_label_offset(pos, 2))
    assert a[0] < 0 < b[0]  # each label on the side away from the other node
    assert np.hypot(*(b - a)) > 10  # offset points: the two labels do not overlap
