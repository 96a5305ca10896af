"""What a world source reports: an error naming the file, line and field, and warnings."""

from __future__ import annotations


class WorldFileError(ValueError):
    """A world file that cannot be read: where (file, line) and what (field, reason)."""

    def __init__(self, source: str, reason: str, line: int | None = None, field: str = "") -> None:
        self.source = source
        self.reason = reason
        self.line = line
        self.field = field
        where = source if line is None else f"{source}, line {line}"
        super().__init__(f"{where}: {field}: {reason}" if field else f"{where}: {reason}")
