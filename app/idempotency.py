"""``Idempotency-Key`` on the create requests (``POST /runs``, ``POST /studies``).

A client that timed out, or got a 503, cannot know whether its run was created; retrying a
plain POST could create a second one (a burst of 300 creations left 26 runs behind requests
the client had given up on). With a key, the first request stores the key, a hash of its
body and what it created, in the same transaction as the resource; a retry with the same key
and body gets that resource back (the first answer's status) and creates nothing, and the
same key with another body is a 422. Two requests racing with one key: the database's unique
index lets one commit, the other finds its row and answers as a retry.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.models import IdempotencyKeyRow
from app.errors import InvalidInput

HEADER = "Idempotency-Key"
KEY_MAX = 255


def checked_key(value: str | None) -> str | None:
    """The header's key, or None without one; 1–255 visible ASCII characters, else a 422."""
    if value is None:
        return None
    if not 1 <= len(value) <= KEY_MAX or not all(33 <= ord(c) <= 126 for c in value):
        raise InvalidInput(
            f"1 to {KEY_MAX} visible ASCII characters (a UUID is a good key), "
            f"got {len(value)} characters",
            HEADER,
        )
    return value


def request_hash(body: BaseModel) -> str:
    """sha256 of the body as validated, keys sorted: the same request, however formatted."""
    text = json.dumps(body.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Prior:
    """What the key's first request created and answered."""

    run_id: int | None
    study_id: int | None
    status: int


@dataclass(frozen=True)
class Keyed:
    """A create request that came with a key: its endpoint, key and body's hash."""

    endpoint: str
    key: str
    digest: str

    def prior(self, session: Session) -> Prior | None:
        """The first request's outcome for the key, or None if the key is new; a 422 if
        the key was used for another body."""
        row = session.scalar(
            select(IdempotencyKeyRow).where(
                IdempotencyKeyRow.endpoint == self.endpoint, IdempotencyKeyRow.key == self.key
            )
        )
        if row is None:
            return None
        if row.request_hash != self.digest:
            raise InvalidInput(
                f"this key was used for another {self.endpoint} request (another body); "
                "use a new key for a new request",
                HEADER,
            )
        return Prior(row.run_id, row.study_id, row.status)

    def remember(self, session: Session, **created: Any) -> None:
        """Store the key in the session's transaction with what it created (``run_id=`` or
        ``study_id=``) and the status answered (``status=``)."""
        session.add(
            IdempotencyKeyRow(
                endpoint=self.endpoint, key=self.key, request_hash=self.digest, **created
            )
        )


def keyed(endpoint: str, header: str | None, body: BaseModel) -> Keyed | None:
    """The request's key (checked, see :func:`checked_key`) with its body's hash; None
    without a key."""
    key = checked_key(header)
    return None if key is None else Keyed(endpoint, key, request_hash(body))


def commit(session: Session, keyed: Keyed | None) -> Prior | None:
    """Commit the request's transaction; None once committed. If a request racing this one
    committed the same key first (the unique index refused ours), roll back and return what
    that one created: the caller answers as its retry."""
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        done = keyed.prior(session) if keyed is not None else None
        if done is None:
            raise
        return done
    return None
