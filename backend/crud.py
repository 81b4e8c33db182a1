"""Users and tokens: tokens are random, shown once, stored as SHA-256 digests, compared in constant time.

A token is accepted while it has not expired (`Token.expires`) and its user is not disabled
(`User.disabled`); managing them (list, revoke, disable, serve's own token) is `backend.accounts`.
"""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Token, User
from backend.timeutil import aware, now
from backend.tokens import hash_token, lookup, new_token

__all__ = ["hash_token"]  # re-exported: its home is backend.tokens

TOKEN_PREFIX = "nl_"
#: The allowed range of a token's lifetime in days (`--expires-days`): one day to ten years.
EXPIRES_DAYS_RANGE = (1, 3650)

# Why a token is refused (the 401's detail).
INVALID_TOKEN = "Invalid token"
EXPIRED_TOKEN = "Token expired"
DISABLED_USER = "User disabled"


class UserExists(ValueError):
    pass


def expiry(expires_days: int | None, start: datetime | None = None) -> datetime | None:
    """The instant a token of `expires_days` days expires (None: never); ValueError outside
    EXPIRES_DAYS_RANGE, naming the value and the range (the caller names the field)."""
    if expires_days is None:
        return None
    lo, hi = EXPIRES_DAYS_RANGE
    if isinstance(expires_days, bool) or not isinstance(expires_days, int) or not lo <= expires_days <= hi:
        raise ValueError(f"{expires_days!r} is out of range (allowed: an integer from {lo} to {hi} days)")
    return (start or now()) + timedelta(days=expires_days)


def issue_token(session: Session, user: User, expires_days: int | None = None, label: str | None = None) -> str:
    """A new token for `user` (committed); the caller shows it once, only its digest is kept."""
    token = new_token(TOKEN_PREFIX)
    session.add(Token(user_id=user.id, token_hash=hash_token(token), expires=expiry(expires_days), label=label))
    session.commit()
    return token


def create_user(session: Session, name: str, admin: bool = False,
                expires_days: int | None = None) -> tuple[User, str]:
    """Create a user and its first token; raises UserExists if the name is taken."""
    expiry(expires_days)  # a bad lifetime creates nothing
    if session.scalar(select(User).where(User.name == name)) is not None:
        raise UserExists(f"user {name!r} already exists")
    user = User(name=name, is_admin=admin)
    session.add(user)
    session.commit()
    return user, issue_token(session, user, expires_days)


def ensure_user_token(session: Session, name: str, admin: bool = False) -> str:
    """A fresh token for `name`, creating the user if needed (for `nacrelab serve`'s login URL)."""
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        return create_user(session, name, admin)[1]
    return issue_token(session, user)


def check_token(session: Session, token: str) -> tuple[User | None, str]:
    """The user owning `token` and "" if it is accepted, else None and why (INVALID_TOKEN,
    EXPIRED_TOKEN, DISABLED_USER). The lookup is by digest; the final comparison is constant-time."""
    row = lookup(session, Token, token)
    if row is None:
        return None, INVALID_TOKEN
    if row.expires is not None and aware(row.expires) <= now():
        return None, EXPIRED_TOKEN
    if row.user.disabled:
        return None, DISABLED_USER
    return row.user, ""


def authenticate(session: Session, token: str) -> User | None:
    """The user owning `token` if it is accepted (not expired, user not disabled), else None."""
    return check_token(session, token)[0]
