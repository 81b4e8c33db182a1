"""Users and tokens: tokens are random, shown once, stored as SHA-256 digests, compared in constant time."""

from __future__ import annotations

import hashlib
import hmac
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Token, User

TOKEN_PREFIX = "nl_"


class UserExists(ValueError):
    pass


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


def issue_token(session: Session, user: User) -> str:
    """A new token for `user` (committed); the caller shows it once, only its digest is kept."""
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    session.add(Token(user_id=user.id, token_hash=hash_token(token)))
    session.commit()
    return token


def create_user(session: Session, name: str, admin: bool = False) -> tuple[User, str]:
    """Create a user and its first token; raises UserExists if the name is taken."""
    if session.scalar(select(User).where(User.name == name)) is not None:
        raise UserExists(f"user {name!r} already exists")
    user = User(name=name, is_admin=admin)
    session.add(user)
    session.commit()
    return user, issue_token(session, user)


def ensure_user_token(session: Session, name: str, admin: bool = False) -> str:
    """A fresh token for `name`, creating the user if needed (for `nacrelab serve`'s login URL)."""
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        return create_user(session, name, admin)[1]
    return issue_token(session, user)


def authenticate(session: Session, token: str) -> User | None:
    """The user owning `token`, or None. The lookup is by digest; the final comparison is constant-time."""
    digest = hash_token(token)
    row = session.scalar(select(Token).where(Token.token_hash == digest))
    if row is None or not hmac.compare_digest(row.token_hash, digest):
        return None
    return row.user
