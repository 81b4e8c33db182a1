"""The Redis and database passwords of docker compose's secrets: `REDIS_PASSWORD_FILE` and
`DATABASE_PASSWORD_FILE` put the file's password into the URL every process uses (contract.config), the
URL that carries it is masked in logs and printed lines, and the heartbeat sidecar gets it by
environment, not on its command line."""

from __future__ import annotations

from pathlib import Path

import pytest

from backend.core.config import Settings
from backend.log_redaction import redact
from contract import config
from worker.heartbeat import REDIS_URL_ENV, Sidecar


@pytest.fixture
def secrets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "redis_password").write_text("r3dis/pw@x\n")
    (tmp_path / "postgres_password").write_text("  pg pw\n")
    monkeypatch.setenv("REDIS_PASSWORD_FILE", str(tmp_path / "redis_password"))
    monkeypatch.setenv("DATABASE_PASSWORD_FILE", str(tmp_path / "postgres_password"))
    monkeypatch.setenv("REDIS_URL", "redis://redis:6379/0")
    monkeypatch.setenv("DATABASE_URL", "postgresql+psycopg://nacrelab@postgres:5432/nacrelab")
    return tmp_path


def test_the_password_file_fills_the_url(secrets: Path) -> None:
    assert config.redis_url() == "redis://:r3dis%2Fpw%40x@redis:6379/0"
    assert config.database_url() == "postgresql+psycopg://nacrelab:pg%20pw@postgres:5432/nacrelab"
    s = Settings()
    assert s.redis_url == config.redis_url() and s.database_url == config.database_url()
    # the drivers read back the password as written in the file
    import redis
    from sqlalchemy.engine import make_url

    assert redis.ConnectionPool.from_url(s.redis_url).connection_kwargs["password"] == "r3dis/pw@x"
    assert make_url(s.database_url).password == "pg pw"
    # and the logs never show it
    assert redact(s.redis_url) == "redis://:***@redis:6379/0"
    assert redact(s.database_url) == "postgresql+psycopg://nacrelab:***@postgres:5432/nacrelab"


def test_a_url_with_its_own_password_or_no_host_is_left_alone(secrets: Path) -> None:
    assert config.redis_url("redis://:own@h:1/0") == "redis://:own@h:1/0"
    assert config.database_url("sqlite:///x.sqlite") == "sqlite:///x.sqlite"
    assert config.redis_url(config.redis_url()) == config.redis_url()  # applying twice is once


def test_without_the_variables_nothing_changes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("REDIS_PASSWORD_FILE", raising=False)
    monkeypatch.delenv("REDIS_URL", raising=False)
    assert config.redis_url() == config.DEFAULT_REDIS_URL


def test_a_missing_or_empty_password_file_is_an_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("REDIS_PASSWORD_FILE", str(tmp_path / "absent"))
    with pytest.raises(RuntimeError, match="absent: cannot read the password file"):
        config.redis_url("redis://redis:6379/0")
    (tmp_path / "empty").write_text("\n")
    monkeypatch.setenv("REDIS_PASSWORD_FILE", str(tmp_path / "empty"))
    with pytest.raises(RuntimeError, match="empty"):
        config.redis_url("redis://redis:6379/0")


def test_the_heartbeat_sidecar_gets_the_url_by_environment() -> None:
    url = "redis://:hunter2@redis:6379/0"
    side = Sidecar(url, "job1", "lock-token", 5.0, 30.0, 30.0)
    assert not any("hunter2" in arg for arg in side.cmd) and "--redis-url" not in side.cmd
    assert side.redis_url == url and REDIS_URL_ENV == "NACRELAB_HEARTBEAT_REDIS_URL"
