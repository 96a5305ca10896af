"""Errors of the service with their HTTP status; the API turns them into JSON bodies."""

from __future__ import annotations

import re

# a file path of two or more parts (/usr/lib/..., C:\\x\\y): the server's layout is not the
# client's business
_PATH = re.compile(r"(?:[A-Za-z]:)?(?:[\\/][\w.+@~-]+){2,}[\\/]?")
REASON_MAX = 300
# What an error may echo of the input: one value (a key, a string) and a whole message (whose
# echoes the lower layers format, e.g. sim's `unknown 'x'`, which cannot use shorten). Before
# this a 500 kB bad string came back twice, in detail and in errors: a 1 MB 422.
ECHO_MAX = 200
MESSAGE_MAX = 600


def shorten(text: str, limit: int = ECHO_MAX, keep_end: int = 0) -> str:
    """``text`` as an error message may echo it: whole up to ``limit`` characters, else its
    first ``limit − keep_end`` characters, its length and its last ``keep_end`` characters
    (``abc…(500000 characters)``; a message keeps its end: ``…(500061 characters)…xyz';
    choose one of …``). The one helper for every echo of the input: values where the
    service formats them, messages and field paths where the API writes an error body
    (app/api/errors.py)."""
    if len(text) <= limit:
        return text
    head, tail = text[: limit - keep_end], text[len(text) - keep_end :] if keep_end else ""
    return f"{head}…({len(text)} characters)" + (f"…{tail}" if tail else "")


def public_reason(text: str | None) -> str | None:
    """What of a stored failure an API response may carry: its first line (no traceback),
    without file paths, at most REASON_MAX characters. The whole text belongs in the log."""
    if text is None:
        return None
    first = text.strip().splitlines()[0] if text.strip() else ""
    return shorten(_PATH.sub("<path>", first), REASON_MAX)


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
