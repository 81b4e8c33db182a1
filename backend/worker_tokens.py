"""Worker tokens: the credential of a remote worker (`nacrelab worker-token add | list | revoke`).

A worker token is not a user's: it opens the worker endpoints (`contract.worker_api.PREFIX`: a job's
spec, checkpoint, result and outcome) and nothing else, and a user token does not open them. Like a
user token it is random, shown once and stored as its SHA-256 digest only; revoking deletes it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from backend import tokens
from backend.models import WorkerToken
from backend.timeutil import aware
from contract.worker_api import TOKEN_PREFIX

#: A worker token's name: what `worker-token list` shows and `revoke` takes (a host, a cluster).
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.@-]{0,99}")


class WorkerTokenExists(ValueError):
    pass


class NoSuchWorkerToken(LookupError):
    def __init__(self, name: str) -> None:
        super().__init__(f"no worker token {name!r}")


@dataclass(frozen=True)
class WorkerTokenInfo:
    name: str
    created: datetime
    last_used: datetime | None


def check_name(name: str) -> str:
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise ValueError(f"worker token name {name!r} is not allowed (1 to 100 letters, digits, '_.@-', "
                         "starting with a letter or digit)")
    return name


def add(session: Session, name: str) -> str:
    """Create worker token `name` (committed) and return the token, the only time it is shown."""
    check_name(name)
    if session.scalar(select(WorkerToken).where(WorkerToken.name == name)) is not None:
        raise WorkerTokenExists(f"worker token {name!r} already exists (revoke it first to replace it)")
    token = tokens.new_token(TOKEN_PREFIX)
    session.add(WorkerToken(name=name, token_hash=tokens.hash_token(token)))
    session.commit()
    return token


def revoke(session: Session, name: str) -> None:
    """Delete worker token `name` (committed): a worker holding it is refused at its next request."""
    n = session.execute(delete(WorkerToken).where(WorkerToken.name == name)).rowcount
    session.commit()
    if not n:
        raise NoSuchWorkerToken(name)


def list_tokens(session: Session) -> list[WorkerTokenInfo]:
    return [WorkerTokenInfo(w.name, aware(w.created), aware(w.last_used))
            for w in session.scalars(select(WorkerToken).order_by(WorkerToken.id))]


def check(session: Session, token: str) -> WorkerToken | None:
    """The worker token row of `token`, or None (`backend.tokens.lookup`: by digest, constant-time)."""
    return tokens.lookup(session, WorkerToken, token)


def touch(session: Session, row: WorkerToken) -> None:
    """Record a request made with `row`, at most once per LAST_USED_RESOLUTION_S (as for users)."""
    tokens.touch_last_used(session, row)
