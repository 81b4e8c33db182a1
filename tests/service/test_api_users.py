"""Users and tokens (`nacrelab user add`), the scheduler's single-holder lock, the dashboard mount."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

from sqlalchemy import select
from test_api_support import REDIS_URL, ROOT, Api, make_settings

from backend.core.config import Settings
from backend.crud import authenticate, ensure_user_token
from backend.db import Database
from backend.models import Token, User
from backend.scheduler import Scheduler

pytest_plugins = ["test_api_support"]  # the shared fixtures


def test_user_add_prints_a_token_stored_only_hashed(tmp_path: Path) -> None:
    env = {"NACRELAB_DATA_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", "add", "carol", "--admin"], cwd=ROOT,
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    token = out.stdout.strip()
    assert token.startswith("nl_") and len(token) == 46 and "\n" not in token
    again = subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", "add", "carol"], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=60)
    assert (again.returncode, again.stderr.strip()) == (1, "nacrelab user add: user 'carol' already exists")
    db = Database(Settings(data_dir=tmp_path))  # the same registry: the SQLite file in the data directory
    assert (tmp_path / "registry.sqlite").is_file()
    with db.session() as s:
        (row,) = s.scalars(select(Token)).all()
        assert row.token_hash == hashlib.sha256(token.encode()).hexdigest() and token not in row.token_hash
        user = authenticate(s, token)
        assert user is not None and user.name == "carol" and user.is_admin
        assert authenticate(s, token + "x") is None and authenticate(s, "") is None
        second = ensure_user_token(s, "carol")  # nacrelab serve's login token: another one, same user
        assert second != token and authenticate(s, second).name == "carol"
        assert len(s.scalars(select(User)).all()) == 1
    db.dispose()


def test_one_scheduler_at_a_time(tmp_path: Path, flushed_redis) -> None:  # noqa: ANN001
    a = Api(make_settings(tmp_path))
    try:
        s1 = Scheduler(a.settings, a.state.db, a.state.redis, a.state.celery)
        s2 = Scheduler(a.settings, a.state.db, a.state.redis, a.state.celery)
        assert s1._hold_lock() and not s2._hold_lock() and s1._hold_lock()
        flushed_redis.delete("nacrelab:scheduler_lock")  # the holder died and its lock expired
        assert s2._hold_lock() and not s1._hold_lock()
    finally:
        a.close()


def test_dashboard_is_served_at_root_when_present(tmp_path: Path, flushed_redis) -> None:  # noqa: ANN001
    front = tmp_path / "frontend"
    front.mkdir()
    (front / "index.html").write_text("<!doctype html><title>NacreLab</title>")
    (front / "__init__.py").write_text("")
    a = Api(make_settings(tmp_path, frontend_dir=front))
    try:
        r = a.client.get("/")
        assert r.status_code == 200 and "<title>NacreLab</title>" in r.text
        assert a.client.get("/__init__.py").status_code == 404
        assert a.client.get("/api/v1/healthz").json()["status"] == "ok"  # the API still wins
        assert a.client.get("/static/plotly.min.js").status_code == 200
    finally:
        a.close()
    assert REDIS_URL.endswith("/12")
