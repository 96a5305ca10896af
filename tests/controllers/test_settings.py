"""Level0Settings: validation at config time (finite numbers, IPOPT options IPOPT accepts)."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from controllers.settings import Level0Settings


@pytest.mark.parametrize(
    ("options", "reason"),
    [
        ({"x": 1}, r"IPOPT rejects x = 1: No such IPOPT option: x"),
        ({"max_iter": -3}, r'IPOPT rejects max_iter = -3: "-3" is not a valid setting'),
        ({"print_level": 0, "tol": "abc"}, r"IPOPT rejects tol = 'abc': type mismatch"),
    ],
)
def test_ipopt_options_are_checked_by_ipopt_when_validated(options: dict, reason: str) -> None:
    with pytest.raises(ValidationError, match=reason) as e:
        Level0Settings(ipopt_options=options)
    assert e.value.errors()[0]["loc"] == ("ipopt_options",)


def test_valid_ipopt_options_pass() -> None:
    opts = {"print_level": 0, "tol": 1e-7, "max_iter": 50, "hessian_approximation": "exact"}
    assert Level0Settings(ipopt_options=opts).ipopt_options == opts


@pytest.mark.parametrize("field", ["dt", "a_max", "node_tolerance", "goal_weight"])
def test_inf_and_nan_are_rejected(field: str) -> None:
    for bad in (float("inf"), float("nan")):
        with pytest.raises(ValidationError, match=f"{field}\n.*finite number"):
            Level0Settings(**{field: bad})
