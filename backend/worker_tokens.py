"""Worker tokens: the credential of a remote worker (`nacrelab worker-token add | list | revoke |
disable | enable`).

A worker token is not a user's: it opens the worker endpoints (`contract.worker_api.PREFIX`: a job's
spec, checkpoint, result and outcome) and nothing else, and a user token does not open them. Like a
user token it is random, shown once and stored as its SHA-256 digest only (`backend.tokens`);
revoking deletes it. It may expire (`add(..., expires=...)`: from that instant on it is refused) and
be disabled and enabled again; a refused one is answered 401 with `refusal`'s reason.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import UTC, date, datetime, time

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from backend import tokens
from backend.crud import EXPIRES_DAYS_RANGE, expiry
from backend.models import WorkerToken
from backend.timeutil import aware, now
from contract.worker_api import TOKEN_PREFIX

#: A worker token's name: what `worker-token list` shows and `revoke` takes (a host, a cluster).
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.@-]{0,99}")


class WorkerTokenExists(ValueError):
    pass


class NoSuchWorkerToken(LookupError):
    def __init__(self, name: str) -> None:
        super().__init__(f"no worker token {name!r}")


#: A worker token's state, as `worker-token list` shows it.
ENABLED, DISABLED, EXPIRED = "enabled", "disabled", "expired"


@dataclass(frozen=True)
class WorkerTokenInfo:
    name: str
    created: datetime
    last_used: datetime | None
    expires: datetime | None = None  # None: never
    disabled: bool = False
    state: str = ENABLED  # ENABLED, DISABLED or EXPIRED (an expired token stays expired when enabled)

    def as_json(self) -> dict[str, object]:
        def iso(d: datetime | None) -> str | None:
            return d.isoformat() if d is not None else None

        return {"name": self.name, "created": iso(self.created), "last_used": iso(self.last_used),
                "expires": iso(self.expires), "disabled": self.disabled, "state": self.state}


def _utc(d: datetime) -> str:
    return d.astimezone(UTC).strftime("%Y-%m-%d %H:%M UTC")


def state(row: WorkerToken, at: datetime | None = None) -> str:
    """EXPIRED once its expiry has passed (enabling does not help), else DISABLED or ENABLED."""
    expires = aware(row.expires)
    if expires is not None and expires <= (at or now()):
        return EXPIRED
    return DISABLED if row.disabled else ENABLED


def refusal(row: WorkerToken) -> str | None:
    """Why the API refuses worker token `row` (the 401's detail: its name, the reason, what to do),
    or None when it is accepted."""
    st = state(row)
    if st == EXPIRED:
        return (f"Worker token {row.name!r} expired on {_utc(aware(row.expires))}: make a new one "
                f"(nacrelab worker-token revoke {row.name}; nacrelab worker-token add {row.name})")
    if st == DISABLED:
        return f"Worker token {row.name!r} is disabled (nacrelab worker-token enable {row.name} accepts it again)"
    return None


def parse_expiry(expires_in_days: int | None = None, expires_on: str | None = None,
                 start: datetime | None = None) -> datetime | None:
    """The instant a new worker token expires: `expires_in_days` days from `start` (default now), or
    `expires_on`, an ISO date (expires at 00:00 UTC that day) or date-time (UTC unless it says), or
    None (never). ValueError naming the option, the value and the allowed range: one of the two at
    most, and from one day to EXPIRES_DAYS_RANGE[1] days ahead."""
    start = start or now()
    if expires_in_days is not None and expires_on is not None:
        raise ValueError("--expires-in and --expires: give one of them, not both")
    if expires_in_days is not None:
        try:
            return expiry(expires_in_days, start)
        except ValueError as exc:
            raise ValueError(f"--expires-in = {exc}") from None
    if expires_on is None:
        return None
    lo, hi = EXPIRES_DAYS_RANGE
    allowed = f"an ISO date or date-time (2027-06-30, 2027-06-30T18:00+02:00) from {lo} to {hi} days ahead"
    try:
        when = datetime.fromisoformat(expires_on) if "T" in expires_on or " " in expires_on.strip() else \
            datetime.combine(date.fromisoformat(expires_on), time(), UTC)
    except ValueError:
        raise ValueError(f"--expires = {expires_on!r} is not a date (allowed: {allowed})") from None
    when = when if when.tzinfo is not None else when.replace(tzinfo=UTC)
    days = (when - start).total_seconds() / 86400.0
    if not lo <= days <= hi:
        raise ValueError(f"--expires = {expires_on!r} is {days:.1f} days ahead, out of range (allowed: {allowed})")
    return when


def check_name(name: str) -> str:
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise ValueError(f"worker token name {name!r} is not allowed (1 to 100 letters, digits, '_.@-', "
                         "starting with a letter or digit)")
    return name


def add(session: Session, name: str, expires: datetime | None = None) -> str:
    """Create worker token `name` (committed), refused from `expires` on (None: never; see
    `parse_expiry`), and return the token, the only time it is shown."""
    check_name(name)
    if session.scalar(select(WorkerToken).where(WorkerToken.name == name)) is not None:
        raise WorkerTokenExists(f"worker token {name!r} already exists (revoke it first to replace it)")
    token = tokens.new_token(TOKEN_PREFIX)
    session.add(WorkerToken(name=name, token_hash=tokens.hash_token(token), expires=expires))
    session.commit()
    return token


def revoke(session: Session, name: str) -> None:
    """Delete worker token `name` (committed): a worker holding it is refused at its next request."""
    n = session.execute(delete(WorkerToken).where(WorkerToken.name == name)).rowcount
    session.commit()
    if not n:
        raise NoSuchWorkerToken(name)


def set_disabled(session: Session, name: str, disabled: bool) -> bool:
    """Disable (refused at its next request, kept for `enable`) or enable worker token `name`
    (committed); whether it changed anything."""
    row = session.scalar(select(WorkerToken).where(WorkerToken.name == name))
    if row is None:
        raise NoSuchWorkerToken(name)
    changed = row.disabled != disabled
    row.disabled = disabled
    session.commit()
    return changed


def list_tokens(session: Session) -> list[WorkerTokenInfo]:
    t = now()
    return [WorkerTokenInfo(w.name, aware(w.created), aware(w.last_used), aware(w.expires), w.disabled, state(w, t))
            for w in session.scalars(select(WorkerToken).order_by(WorkerToken.id))]


def check(session: Session, token: str) -> WorkerToken | None:
    """The worker token row of `token`, or None (`backend.tokens.lookup`: by digest, constant-time),
    whatever its state: `refusal(row)` says whether it is accepted."""
    return tokens.lookup(session, WorkerToken, token)


def touch(session: Session, row: WorkerToken) -> None:
    """Record a request made with `row`, at most once per LAST_USED_RESOLUTION_S (as for users)."""
    tokens.touch_last_used(session, row)
