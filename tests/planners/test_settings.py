"""Level1Settings: documented defaults and validation."""

from __future__ import annotations

import numpy as np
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


def test_p_e_has_one_rule_wherever_it_is_a_field() -> None:
    import math

    from pydantic import TypeAdapter, ValidationError

    from planners.bounds import pe_bounds
    from planners.settings import Confidence, check_confidence

    adapter = TypeAdapter(Confidence)
    assert adapter.validate_python(0.5) == 0.5 == check_confidence(0.5)
    for bad in (0.0, 1.0, -0.1, 1.5, math.nan, math.inf):
        with pytest.raises(ValidationError, match="strictly between 0 and 1"):
            adapter.validate_python(bad)
        # the settings refuse NaN and inf for every float field first (allow_inf_nan)
        finite = "strictly between 0 and 1" if math.isfinite(bad) else "finite number"
        with pytest.raises(ValidationError, match=finite):
            Level1Settings(p_e=bad)
        with pytest.raises(ValueError, match="p_e: P_E must lie strictly between 0 and 1"):
            pe_bounds(np.array([1.0, 2.0]), bad, 0.0, 10.0)
    schema = adapter.json_schema()
    assert (schema["exclusiveMinimum"], schema["exclusiveMaximum"]) == (0, 1)
