"""Secret tokens, for users (`backend.crud`) and workers (`backend.worker_tokens`) alike: made here,
stored as a digest, looked up in constant time, their use recorded to the minute.

A token is `prefix` + 32 random bytes (URL-safe base64, 43 characters), shown once; the registry
keeps only its SHA-256 hex digest (`hash_token`), so a copy of the database opens nothing. A lookup
finds the row by digest (an index hit) and confirms it with `hmac.compare_digest`, so the answer's
timing does not depend on how much of a guess matches.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from datetime import timedelta
from typing import TypeVar

from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from backend.timeutil import aware, now

#: Random bytes in a token (256 bits).
TOKEN_BYTES = 32
#: `last_used` is written at most once per this many seconds per user or worker token: a busy
#: dashboard polling every second costs one UPDATE a minute, not one per request, and a minute is
#: enough to tell who is active.
LAST_USED_RESOLUTION_S = 60.0


Row = TypeVar("Row")


def new_token(prefix: str) -> str:
    """A fresh random token starting with `prefix` (`nl_` for users, `nlw_` for workers)."""
    return prefix + secrets.token_urlsafe(TOKEN_BYTES)


def hash_token(token: str) -> str:
    """The SHA-256 hex digest of `token`: what the registry stores instead of the token."""
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


def lookup(session: Session, model: type[Row], token: str) -> Row | None:
    """The row of `model` (a table with a unique `token_hash` column) holding `token`'s digest, or
    None. Found by digest; the final comparison is constant-time."""
    digest = hash_token(token)
    row = session.scalar(select(model).where(model.token_hash == digest))  # type: ignore[attr-defined]
    if row is None or not hmac.compare_digest(row.token_hash, digest):
        return None
    return row


def touch_last_used(session: Session, row: object) -> bool:
    """Record a request made by `row` (a User or a WorkerToken: an `id` and a `last_used` column) at
    most once per LAST_USED_RESOLUTION_S (committed); whether it wrote. The in-memory value decides
    without a query; the UPDATE's own condition keeps concurrent API processes from writing it twice
    in the same minute."""
    model = type(row)
    t = now()
    window = timedelta(seconds=LAST_USED_RESOLUTION_S)
    last = aware(row.last_used)  # type: ignore[attr-defined]
    if last is not None and t - last < window:
        return False
    res = session.execute(update(model).where(model.id == row.id,  # type: ignore[attr-defined]
                                              or_(model.last_used.is_(None),  # type: ignore[attr-defined]
                                                  model.last_used < t - window))  # type: ignore[attr-defined]
                          .values(last_used=t).execution_options(synchronize_session=False))
    session.commit()
    if res.rowcount:  # the loaded row agrees with the table, and no later flush writes it again
        set_committed_value(row, "last_used", t)
    return bool(res.rowcount)
