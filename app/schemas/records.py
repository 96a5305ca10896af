"""Response models derived from :mod:`sim.results`' records: each field is declared there once.

``@from_records(Record, ...)`` on a model class makes it a pydantic model of the records'
fields as results.json has them (:func:`sim.results.fields_of`, and a day's totals,
:func:`sim.results.totals_of`), in the records' order, every one required (a response
always carries it); a float the record marks ``NaNFloat`` is ``number | null``, as its NaN is
served. The class body keeps what the wire adds: its config, its docstring (the OpenAPI
description), fields of its own (appended) and fields that replace a record's (in place).
"""

from __future__ import annotations

import typing
from collections.abc import Callable, Collection
from typing import Annotated, Any, TypeVar, cast

from pydantic import BaseModel, ConfigDict, create_model

from sim.results import MayBeNaN, fields_of, totals_of

FROM_ROWS = ConfigDict(from_attributes=True)

M = TypeVar("M", bound=BaseModel)


def wire_type(tp: Any) -> Any:
    """A record field's type on the wire: a float that may be NaN is ``float | None``."""
    if typing.get_origin(tp) is Annotated and MayBeNaN in tp.__metadata__:
        return float | None
    return tp


def from_records(
    *records: type, exclude: Collection[str] = (), computed: bool = True
) -> Callable[[type[M]], type[M]]:
    """The decorated model with the fields of ``records`` (but ``exclude``) before its own.

    ``computed``: with the records' ``computed_field`` properties (off: their own fields).
    """

    def build(cls: type[M]) -> type[M]:
        fields: dict[str, Any] = {}
        for record in records:
            declared = {**fields_of(record, computed), **totals_of(record)}
            for name, tp in declared.items():
                if name not in exclude:
                    fields[name] = (wire_type(tp), ...)
        for name, info in cls.model_fields.items():  # the class's own: replace or append
            fields[name] = (info.annotation, info)
        model = create_model(
            cls.__name__,
            __config__=cls.model_config,
            __doc__=cls.__doc__,
            __module__=cls.__module__,
            **fields,
        )
        return cast(type[M], model)

    return build
