"""Errors of the service with their HTTP status; the API turns them into JSON bodies."""

from __future__ import annotations

import re

# a file path of two or more parts (/usr/lib/..., C:\\x\\y): the server's layout is not the
# client's business
_PATH = re.compile(r"(?:[A-Za-z]:)?(?:[\\/][\w.+@~-]+){2,}[\\/]?")
REASON_MAX = 300


def public_reason(text: str | None) -> str | None:
    """What of a stored failure an API response may carry: its first line (no traceback),
    without file paths, at most REASON_MAX characters. The whole text belongs in the log."""
    if text is None:
        return None
    first = text.strip().splitlines()[0] if text.strip() else ""
    first = _PATH.sub("<path>", first)
    return first if len(first) <= REASON_MAX else first[: REASON_MAX - 1] + "…"


class ApiError(Exception):
    """An error a client can act on: ``field`` names the input at fault (None: the resource)."""

    status = 400
    retry_after: int | None = None  # seconds, sent as Retry-After (429, 503)

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    @property
    def detail(self) -> str:
        return f"{self.field}: {self.message}" if self.field else self.message


class InvalidInput(ApiError):
    status = 422


class NotFound(ApiError):
    status = 404


class Conflict(ApiError):
    status = 409
