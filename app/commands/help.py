"""Help pages that show a boolean flag as a flag.

Typer's rich help prints every option's type, flags included (``--on-divergence <bool>``,
even ``--help <bool>``), as if they took a value; its plain help skips the type of a flag.
An empty metavar makes the rich help print nothing there too. Commands and groups get these
classes through ``cls=``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import typer.core

if TYPE_CHECKING:
    # typer vendors click: the Context its commands' get_params() takes is this base class
    # of typer.Context (typer exports no public name for it)
    from typer._click.core import Context


def _plain_flags(params: list[Any]) -> list[Any]:
    for p in params:
        # typer's options are its own (vendored click) classes, so test for TyperOption
        if isinstance(p, typer.core.TyperOption) and p.is_flag and p.metavar is None:
            p.metavar = ""
    return params


class FlagCommand(typer.core.TyperCommand):
    def get_params(self, ctx: Context) -> list[Any]:
        return _plain_flags(super().get_params(ctx))


class FlagGroup(typer.core.TyperGroup):
    def get_params(self, ctx: Context) -> list[Any]:
        return _plain_flags(super().get_params(ctx))
