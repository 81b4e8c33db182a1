"""`backend.tokens`, the one home of token generation, digests, constant-time lookup and `last_used`,
for user tokens and worker tokens alike, on the real registry (an SQLite file and a PostgreSQL schema).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy import select, update
from sqlalchemy.orm import Session
from test_api_support import make_settings

from backend import accounts, crud, tokens, worker_tokens
from backend.db import Database
from backend.models import Token, User, WorkerToken
from backend.timeutil import aware, now

pytest_plugins = ["test_api_support"]  # the shared fixtures (db_url: SQLite file or PostgreSQL schema)

BACKEND = Path(__file__).resolve().parents[2] / "backend"


@pytest.fixture
def session(tmp_path: Path, db_url: str | None) -> Iterator[Session]:
    db = Database(make_settings(tmp_path, db_url))
    db.migrate()
    with db.session() as s:
        yield s
    db.engine.dispose()


def test_a_token_is_its_prefix_and_256_random_bits() -> None:
    made = {tokens.new_token("nlw_") for _ in range(100)}
    assert len(made) == 100
    assert all(re.fullmatch(r"nlw_[A-Za-z0-9_-]{43}", t) for t in made)
    assert tokens.hash_token("nl_abc") == hashlib.sha256(b"nl_abc").hexdigest()


def test_users_and_workers_share_one_lookup(session: Session) -> None:
    _, user_token = crud.create_user(session, "alice")
    worker_token = worker_tokens.add(session, "node-1")
    # only digests are stored, the same digest for both kinds
    assert session.scalar(select(Token.token_hash)) == tokens.hash_token(user_token)
    assert session.scalar(select(WorkerToken.token_hash)) == tokens.hash_token(worker_token)
    assert tokens.lookup(session, Token, user_token).user.name == "alice"
    assert tokens.lookup(session, WorkerToken, worker_token).name == "node-1"
    # each kind is looked up in its own table only; a near miss finds nothing
    assert tokens.lookup(session, WorkerToken, user_token) is None
    assert tokens.lookup(session, Token, worker_token) is None
    assert tokens.lookup(session, Token, user_token[:-1] + ("A" if user_token[-1] != "A" else "B")) is None
    assert worker_tokens.check(session, worker_token).name == "node-1"
    assert crud.check_token(session, user_token)[0].name == "alice"


def test_last_used_is_written_once_a_minute_for_both_kinds(session: Session) -> None:
    user, _ = crud.create_user(session, "alice")
    worker_tokens.add(session, "node-1")
    row = session.scalar(select(WorkerToken))
    for model, obj in ((User, user), (WorkerToken, row)):
        t0 = now()
        assert tokens.touch_last_used(session, obj) is True
        assert tokens.touch_last_used(session, obj) is False  # within the minute: no write
        first = aware(session.scalar(select(model.last_used).where(model.id == obj.id)))
        assert t0 <= first <= now() and aware(obj.last_used) == first
        session.execute(update(model).where(model.id == obj.id)
                        .values(last_used=first - timedelta(seconds=tokens.LAST_USED_RESOLUTION_S + 1)))
        session.commit()
        session.expire(obj)
        assert tokens.touch_last_used(session, obj) is True  # a minute later: written again


def test_token_code_has_one_home() -> None:
    """The callers import the one definition; no other backend module makes, hashes or compares tokens."""
    assert crud.hash_token is tokens.hash_token
    assert accounts.touch_last_used is tokens.touch_last_used
    assert accounts.LAST_USED_RESOLUTION_S == tokens.LAST_USED_RESOLUTION_S
    for path in BACKEND.rglob("*.py"):
        if path.name == "tokens.py" and path.parent == BACKEND:
            continue
        text = path.read_text()
        for needle in ("token_urlsafe", "compare_digest", "hashlib.sha256(token"):
            assert needle not in text, f"{path.relative_to(BACKEND.parent)} has its own {needle}"
