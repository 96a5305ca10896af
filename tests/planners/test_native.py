"""The router's compiled label loops (planners/native.py) against the interpreted ones."""

from __future__ import annotations

import gc
import importlib
import itertools
import os
from pathlib import Path

import pytest

import planners.routing as routing
from planners import native
from planners.instances import random_instance
from planners.routing import Route, route_group

INTERPRETED = importlib.import_module("planners.labels")


def _bits(r: Route) -> tuple[object, ...]:
    """A route with its floats as hex: equal means bit for bit."""
    charges = tuple(float(c).hex() for c in r.charge_times)
    return (r.nodes, charges, r.served, float(r.tour_time).hex(), r.feasible, r.work, r.exact)


def _compiled() -> object:
    ops = native.load("planners.labels")
    if not native.enabled():
        pytest.skip("HIERCTL_COMPILED=0: the interpreted loops are the only ones")
    # a machine with a C compiler (CI's) must have the compiled build, not the fallback
    assert ops is not INTERPRETED and Path(str(ops.__file__)).suffix in (".so", ".pyd")
    return ops


@pytest.mark.parametrize("seed", range(4))
def test_compiled_labels_route_as_the_interpreted_ones_bit_for_bit(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every sub-group of random worlds, charging and time-limited, from the depot and from
    mid-route starts, in one shared lattice as DM1 calls it: the same routes and work."""
    compiled = _compiled()
    problem, _ = random_instance(
        seed, n_customers=8, n_chargers=2, fleet_size=1, time_limit=90.0, reserve_soc=30.0,
        bounds="prior" if seed % 2 else "tight",
    )  # fmt: skip
    customers = list(problem.customers)
    groups = [list(g) for k in (3, 5, 7) for g in itertools.combinations(customers, k)][::7]
    starts = [(None, None, 0.0), (customers[0], 60.0, 20.0), (problem.chargers[0], 15.0, 30.0)]
    got: dict[str, list[tuple[object, ...]]] = {}
    for label, ops in (("interpreted", INTERPRETED), ("compiled", compiled)):
        monkeypatch.setattr(routing, "_ops", ops)
        routing._LATTICES.clear()
        got[label] = [
            _bits(route_group(problem, g, node, soc, t0))
            for node, soc, t0 in starts
            for g in groups
        ]
    assert len(got["compiled"]) > 50
    assert got["compiled"] == got["interpreted"]


def _made_labels(ops: object, problem: object) -> list[list[object]]:
    """The labels of one search's lattice that the label loops made (all but the root)."""
    routing._LATTICES.clear()
    saved = routing._ops
    routing._ops = ops
    try:
        route_group(problem, problem.customers)  # type: ignore[arg-type, attr-defined]
    finally:
        routing._ops = saved
    lattice = routing._LATTICES[0][2]
    labels = [lab for x in lattice.values() if x is not None for lab in x.labels]
    return [lab for lab in labels if lab[4] is not None]


def test_compiled_labels_are_out_of_the_collector_and_freed_all_the_same() -> None:
    """labels.pxd: the compiled loops untrack each label they make (labels form no cycles);
    reference counting still frees them once the lattice drops them."""
    import weakref

    compiled = _compiled()
    problem, _ = random_instance(1, n_customers=6, n_chargers=2, fleet_size=1, reserve_soc=30.0)
    assert all(gc.is_tracked(lab) for lab in _made_labels(INTERPRETED, problem))
    made = _made_labels(compiled, problem)
    assert len(made) > 50
    assert not any(gc.is_tracked(lab) for lab in made)
    probe = type("Probe", (), {})()  # held by one label only, in its parent's slot
    ref = weakref.ref(probe)
    made[-1][4] = probe
    del made, probe
    gc.disable()  # no collector pass: only reference counts can free the label
    try:
        routing._LATTICES.clear()
        assert ref() is None
    finally:
        gc.enable()


def test_the_search_pauses_the_collector_and_restores_it() -> None:
    problem, _ = random_instance(0, n_customers=5, n_chargers=1, fleet_size=1)
    seen = []
    real_extend = routing._ops.extend

    def spy(*args: object) -> object:
        seen.append(gc.isenabled())
        return real_extend(*args)

    class Spied:
        extend = staticmethod(spy)
        close = staticmethod(routing._ops.close)
        homes = staticmethod(routing._ops.homes)

    saved = routing._ops
    routing._ops = Spied
    try:
        assert gc.isenabled()
        route_group(problem, problem.customers)
        assert seen and not any(seen)  # off inside the search ...
        assert gc.isenabled()  # ... and on again after it
        gc.disable()
        route_group(problem, problem.customers)
        assert not gc.isenabled()  # a caller's own choice is kept
    finally:
        gc.enable()
        routing._ops = saved


def test_without_a_compiler_it_warns_once_and_runs_interpreted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HIERCTL_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-cc")
    monkeypatch.setattr(native, "_LOADED", {})
    with pytest.warns(native.NativeBuildWarning, match="no C compiler 'no-such-cc'") as caught:
        ops = native.load("planners.labels")
    assert ops is INTERPRETED and len(caught) == 1
    assert native.load("planners.labels") is ops  # once per process
    assert not any(tmp_path.rglob("*.so"))


def test_compiled_off_gives_the_interpreted_module(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HIERCTL_COMPILED", "0")
    monkeypatch.setattr(native, "_LOADED", {})
    assert native.load("planners.labels") is INTERPRETED


def test_a_build_is_found_by_the_hash_of_its_source(monkeypatch: pytest.MonkeyPatch) -> None:
    compiled = _compiled()
    source = native.sources(Path(INTERPRETED.__file__))
    assert Path(INTERPRETED.__file__).read_bytes() in source  # the source and its .pxd
    assert Path(INTERPRETED.__file__).with_suffix(".pxd").read_bytes() in source
    cc = native._compiler()[0]
    key = native.build_key(source, cc)
    assert Path(str(compiled.__file__)).parent == native.cache_dir()
    assert Path(str(compiled.__file__)).name.startswith(f"labels-{key}")
    assert native.build_key(source + b"\n# edited\n", cc) != key  # an edit builds anew
    assert native.build_key(source, "clang") != key
    # the library is imported from the cache, not built again, by a fresh process's load
    mtime = os.stat(str(compiled.__file__)).st_mtime_ns
    monkeypatch.setattr(native, "_LOADED", {})
    again = native.load("planners.labels")
    assert again.__file__ == compiled.__file__
    assert os.stat(str(compiled.__file__)).st_mtime_ns == mtime
