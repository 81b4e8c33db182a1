"""Managing accounts: list users, revoke their tokens, disable and enable them, `nacrelab serve`'s own
login token, and `last_used` (the CLI's `nacrelab user ...` and the API's authentication call these).

Creating users and checking tokens is `backend.crud`; nothing here ever returns a token's digest.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from backend.crud import issue_token
from backend.models import Token, User
from backend.timeutil import aware, now
from backend.tokens import LAST_USED_RESOLUTION_S, touch_last_used

__all__ = ["LAST_USED_RESOLUTION_S", "touch_last_used"]  # re-exported: their home is backend.tokens

#: The label of `nacrelab serve`'s login token (one per admin: each start replaces the previous one).
SERVE_LABEL = "serve"


class NoSuchUser(LookupError):
    def __init__(self, name: str) -> None:
        super().__init__(f"no user {name!r}")


@dataclass(frozen=True)
class UserInfo:
    """What `nacrelab user list` shows of a user (never a token or its digest)."""

    name: str
    is_admin: bool
    created: datetime
    last_used: datetime | None
    disabled: bool
    tokens: int  # tokens not yet expired
    expires: datetime | None  # when the last of them expires; None: one never does, or there are none

    def as_json(self) -> dict[str, object]:
        def iso(d: datetime | None) -> str | None:
            return d.isoformat() if d is not None else None

        return {"name": self.name, "is_admin": self.is_admin, "created": iso(self.created),
                "last_used": iso(self.last_used), "disabled": self.disabled, "tokens": self.tokens,
                "expires": iso(self.expires)}


def get_user(session: Session, name: str) -> User:
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        raise NoSuchUser(name)
    return user


def list_users(session: Session) -> list[UserInfo]:
    """Every user in creation order, with the count and the latest expiry of their live tokens."""
    t = now()
    out = []
    for user in session.scalars(select(User).order_by(User.id)):
        live = [aware(k.expires) for k in user.tokens if k.expires is None or aware(k.expires) > t]
        expires = None if not live or None in live else max(live)  # type: ignore[type-var]
        out.append(UserInfo(user.name, user.is_admin, aware(user.created), aware(user.last_used), user.disabled,
                            len(live), expires))
    return out


def revoke_tokens(session: Session, name: str) -> int:
    """Delete every token of user `name` (committed); the number deleted. The user and their jobs stay."""
    user = get_user(session, name)
    n = session.execute(delete(Token).where(Token.user_id == user.id)).rowcount
    session.commit()
    session.expire(user, ["tokens"])
    return int(n or 0)


def set_disabled(session: Session, name: str, disabled: bool) -> bool:
    """Disable (no token of theirs is accepted) or enable user `name`; whether it changed anything."""
    user = get_user(session, name)
    changed = user.disabled != disabled
    user.disabled = disabled
    session.commit()
    return changed


def set_quota(session: Session, name: str, quota_bytes: int | None) -> User:
    """User `name`'s own disk quota on stored results (bytes), or None: the service default
    (`NACRELAB_USER_QUOTA_BYTES`). Committed; the user."""
    user = get_user(session, name)
    user.quota_bytes = quota_bytes
    session.commit()
    return user


def new_token(session: Session, name: str, expires_days: int | None = None) -> str:
    """One more token for an existing user (after a revoke, or for a second machine)."""
    return issue_token(session, get_user(session, name), expires_days)


def replace_serve_token(session: Session, name: str) -> str:
    """`nacrelab serve`'s login token for admin `name` (created if missing): the token the previous
    start printed is deleted and a fresh one issued, in one transaction; other tokens stay valid."""
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        user = User(name=name, is_admin=True)
        session.add(user)
        session.flush()
    session.execute(delete(Token).where(Token.user_id == user.id, Token.label == SERVE_LABEL))
    return issue_token(session, user, label=SERVE_LABEL)  # commits the delete with it
