"""Strict wire types shared by the request schemas."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BeforeValidator, Field


def _json_integer(v: Any) -> Any:
    if isinstance(v, bool | str):  # true is no count, "3" no number
        raise ValueError("must be a JSON integer")
    return v


# An integer as JSON Schema has it: 3 and 3.0, not true, "3" or 3.5 (the models are strict,
# where 3.0 would be refused too)
Count = Annotated[int, BeforeValidator(_json_integer), Field(strict=False)]
