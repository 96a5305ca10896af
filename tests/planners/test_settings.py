"""Level1Settings: documented defaults and validation."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from planners.settings import Level1Settings


def test_defaults_documented() -> None:
    s = Level1Settings()
    assert s.p_e == 0.95 and not s.directed and s.charge_policy == "lazy"
    assert all(f.description for f in Level1Settings.model_fields.values())


@pytest.mark.parametrize(
    "kw",
    [
        {"p_e": 1.0},
        {"p_e": 0.0},
        {"soc_threshold": -1},
        {"charge_policy": "x"},
        {"bogus": 1},
        {"soc_threshold": float("inf")},
        {"time_threshold": float("nan")},
        {"model_change_threshold": float("inf")},
    ],
)
def test_bad_values_rejected(kw: dict) -> None:
    with pytest.raises(ValidationError):
        Level1Settings(**kw)
