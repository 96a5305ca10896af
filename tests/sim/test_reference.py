"""sim.reference: exact on counts, nodes and flags, a tolerance on floats, and a first
difference that names its day, vehicle and field."""

from __future__ import annotations

import copy
from pathlib import Path

from sim import reference

TREE = {
    "days": [
        {"day": 1, "vehicles": [{"vehicle": 0, "served": [3, 4], "soc": 51.25, "late": False}]},
        {"day": 2, "vehicles": [{"vehicle": 0, "served": [3], "soc": 40.0, "late": False},
                                {"vehicle": 1, "served": [5], "soc": 62.5, "late": False}]},
    ],
    "summary": {"first_failure_day": None},
}  # fmt: skip


def test_a_tree_equals_itself_and_a_float_within_tolerance() -> None:
    moved = copy.deepcopy(TREE)
    moved["days"][1]["vehicles"][1]["soc"] += 5e-7
    assert reference.differences(TREE, copy.deepcopy(TREE)) == []
    assert reference.differences(TREE, moved) == []


def test_the_first_difference_names_day_vehicle_field_and_both_values() -> None:
    moved = copy.deepcopy(TREE)
    moved["days"][1]["vehicles"][1]["soc"] = 62.5001
    moved["days"][1]["vehicles"][0]["served"] = [4]
    diffs = reference.differences(TREE, moved)
    assert [d.where for d in diffs] == [
        "days › day 2.vehicles › vehicle 0.served[0]",
        "days › day 2.vehicles › vehicle 1.soc",
    ]
    assert (diffs[0].expected, diffs[0].actual) == (3, 4)
    assert "62.5" in str(diffs[1]) and "62.5001" in str(diffs[1]) and "tolerance" in str(diffs[1])


def test_counts_flags_and_lengths_are_exact() -> None:
    moved = copy.deepcopy(TREE)
    moved["days"][0]["vehicles"][0]["late"] = True
    moved["days"][0]["vehicles"][0]["served"].append(9)
    moved["summary"]["first_failure_day"] = 1
    why = [d.why for d in reference.differences(TREE, moved)]
    assert why == ["length", "differs", "differs"]


def test_save_and_load_round_trip_and_the_same_tree_gives_the_same_bytes(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json.gz", tmp_path / "b.json.gz"
    reference.save(TREE, a)
    reference.save(copy.deepcopy(TREE), b)
    assert reference.load(a) == TREE
    assert a.read_bytes() == b.read_bytes()
