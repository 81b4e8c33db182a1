"""Accounts (issue 21): `nacrelab user list | token | revoke | disable | enable`, token expiry, `last_used`,
and `nacrelab serve` replacing its own login token, against the real app and registry (SQLite file and
PostgreSQL schema) and the real CLI entry point (`nacrelab.cli.main`, in this process).
"""

from __future__ import annotations

import json
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import event, select, update
from test_api_support import Api, make_settings

from backend.accounts import LAST_USED_RESOLUTION_S, SERVE_LABEL
from backend.crud import authenticate, hash_token
from backend.db import Database
from backend.models import Token, User
from backend.timeutil import aware, now
from nacrelab.cli import main as nacrelab

pytest_plugins = ["test_api_support"]  # the shared fixtures (db_url: SQLite file or PostgreSQL schema)


class Cli:
    """`nacrelab user ...` on one registry; each call returns (exit code, stdout, stderr)."""

    def __init__(self, capsys: pytest.CaptureFixture[str], data: Path, db_url: str | None) -> None:
        self.capsys = capsys
        self.flags = ["--data", str(data)] + (["--database-url", db_url] if db_url else [])

    def __call__(self, *argv: str) -> tuple[int, str, str]:
        self.capsys.readouterr()
        code = nacrelab(["user", *argv, *self.flags])
        out = self.capsys.readouterr()
        return code, out.out, out.err


def me(api: Api, token: str) -> tuple[int, Any]:
    r = api.client.get("/api/v1/me", headers={"Authorization": f"Bearer {token}"})
    return r.status_code, r.json()


def test_user_list_shows_the_accounts_and_never_a_token(tmp_path: Path, db_url: str | None,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    cli = Cli(capsys, make_settings(tmp_path, db_url).data, db_url)
    t0 = now()
    code, alice, _ = cli("add", "alice", "--expires-days", "30")
    assert code == 0 and alice.startswith("nl_")
    code, root, _ = cli("add", "root", "--admin")
    assert code == 0
    code, table, err = cli("list")
    assert (code, err) == (0, "")
    lines = table.splitlines()
    assert lines[0].split() == ["name", "admin", "created", "last", "used", "disabled", "tokens", "expires"]
    assert [line.split()[0] for line in lines[1:]] == ["alice", "root"]
    code, listed, _ = cli("list", "--json")
    users = {u["name"]: u for u in json.loads(listed)}
    for text in (table, listed):  # neither a token nor its stored digest is ever shown
        for token in (alice.strip(), root.strip()):
            assert token not in text and hash_token(token) not in text
    a, r = users["alice"], users["root"]
    assert (a["is_admin"], a["disabled"], a["last_used"], a["tokens"]) == (False, False, None, 1)
    assert (r["is_admin"], r["disabled"], r["tokens"], r["expires"]) == (True, False, 1, None)
    # 30 days from the issue, which lies between t0 and now (this test takes seconds, not a day)
    expires = datetime.fromisoformat(a["expires"])
    assert t0 + timedelta(days=30) <= expires <= now() + timedelta(days=30)
    assert expires.strftime("%Y-%m-%d %H:%M UTC") in lines[1]


def test_revoke_disable_enable_and_expiry_decide_what_the_api_accepts(
        api: Api, db_url: str | None, capsys: pytest.CaptureFixture[str]) -> None:
    cli = Cli(capsys, api.settings.data, db_url)
    alice, bob = api.tokens["alice"], api.tokens["bob"]
    assert me(api, alice)[0] == 200 and me(api, bob)[0] == 200

    assert cli("revoke", "alice") == (0, "revoked 1 token(s) of alice\n", "")
    assert me(api, alice) == (401, {"detail": "Invalid token"})
    assert me(api, bob)[0] == 200  # only alice's tokens went
    code, fresh, _ = cli("token", "alice")
    status, who = me(api, fresh.strip())
    assert (code, status, who["name"]) == (0, 200, "alice")
    assert me(api, alice)[0] == 401  # the revoked one stays revoked

    assert cli("disable", "bob") == (0, "bob disabled\n", "")
    assert me(api, bob) == (401, {"detail": "User disabled"})
    r = api.req("GET", "/jobs", "bob")  # every route, not only /me
    assert (r.status_code, r.json(), r.headers["www-authenticate"]) == (401, {"detail": "User disabled"}, "Bearer")
    assert cli("disable", "bob") == (0, "bob was already disabled\n", "")
    assert cli("enable", "bob") == (0, "bob enabled\n", "")
    assert me(api, bob)[0] == 200  # the same token works again

    code, short, _ = cli("token", "alice", "--expires-days", "1")
    short = short.strip()
    assert code == 0 and me(api, short)[0] == 200
    # A day's wait is no test: the stored expiry is moved to a second ago, which is what a day later is.
    with api.session() as s:
        s.execute(update(Token).where(Token.token_hash == hash_token(short))
                  .values(expires=now() - timedelta(seconds=1)))
        s.commit()
    assert me(api, short) == (401, {"detail": "Token expired"})
    assert me(api, fresh.strip())[0] == 200  # alice's token without expiry still works


def test_bad_user_commands_are_clear_errors_and_change_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cli = Cli(capsys, make_settings(tmp_path).data, None)
    assert cli("add", "alice")[0] == 0
    for cmd in ("revoke", "disable", "enable", "token"):
        assert cli(cmd, "nobody") == (1, "", f"nacrelab user {cmd}: no user 'nobody'\n")
    for days in ("0", "3651", "-5"):
        assert cli("add", "carol", "--expires-days", days) == (
            2, "", f"nacrelab user add: --expires-days = {days} is out of range "
                   "(allowed: an integer from 1 to 3650 days)\n")
        assert cli("token", "alice", "--expires-days", days)[0] == 2
    assert cli("add", "alice") == (1, "", "nacrelab user add: user 'alice' already exists\n")
    assert cli("add", " ")[2] == "nacrelab user add: NAME must be 1 to 100 characters\n"
    code, listed, _ = cli("list", "--json")
    assert [(u["name"], u["tokens"]) for u in json.loads(listed)] == [("alice", 1)]


def test_last_used_is_written_at_most_once_a_minute_per_user(api: Api) -> None:
    writes: list[str] = []

    def count(conn, cursor, statement: str, *_: Any) -> None:  # noqa: ANN001
        if statement.lstrip().upper().startswith("UPDATE USERS"):
            writes.append(statement)

    event.listen(api.state.db.engine, "before_cursor_execute", count)

    def last_used(name: str):  # noqa: ANN202
        with api.session() as s:
            return aware(s.scalar(select(User.last_used).where(User.name == name)))

    try:
        assert last_used("alice") is None
        t0 = now()
        for _ in range(5):  # a dashboard polling: five requests, one write
            assert api.req("GET", "/jobs", "alice").status_code == 200
        first = last_used("alice")
        assert len(writes) == 1 and t0 <= first <= now()
        assert last_used("bob") is None  # per user
        assert api.req("GET", "/me", "bob").status_code == 200 and len(writes) == 2 and last_used("bob") >= t0
        # a minute later (moved back instead of waited for): the next request writes again
        with api.session() as s:
            s.execute(update(User).where(User.name == "alice")
                      .values(last_used=first - timedelta(seconds=LAST_USED_RESOLUTION_S + 1)))
            s.commit()
        writes.clear()
        assert api.req("GET", "/me", "alice").status_code == 200
        assert len(writes) == 1 and last_used("alice") >= first
        assert api.req("GET", "/me", "alice").status_code == 200 and len(writes) == 1
        assert api.req("GET", "/me", None).status_code == 401 and len(writes) == 1  # no user, no write
    finally:
        event.remove(api.state.db.engine, "before_cursor_execute", count)


def test_serve_replaces_its_own_login_token(tmp_path: Path, db_url: str | None,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from nacrelab.cmd_serve import admin_token

    settings = make_settings(tmp_path, db_url)
    env = {"NACRELAB_DATA_DIR": str(settings.data), "REDIS_URL": str(settings.redis_url)}
    if db_url:
        env["DATABASE_URL"] = db_url
    first = admin_token(env)  # the first start makes the admin
    db = Database(settings)
    try:
        with db.session() as s:
            assert authenticate(s, first).name == "admin"
        code, own, _ = Cli(capsys, settings.data, db_url)("token", "admin")  # the admin's own token
        assert code == 0
        second = admin_token(env)  # a restart
        third = admin_token(env)
        with db.session() as s:
            assert authenticate(s, first) is None and authenticate(s, second) is None
            assert authenticate(s, third).name == "admin" and authenticate(s, own.strip()).name == "admin"
            labels = sorted(str(t.label) for t in s.scalars(select(Token)))
            assert labels == ["None", SERVE_LABEL]  # one token of serve's, not one per start
    finally:
        db.dispose()
