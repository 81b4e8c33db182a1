"""Where an installation keeps its state, the same for every process of it (API, workers, CLI), so
that `serve`, `worker` and `user add` agree: a flag (`override`), else the environment, else a default.

- data directory (registry, results, caches): `NACRELAB_DATA_DIR`; the engine's rule
  (`engine.paths.data_dir`), because the engine keeps its packing and compile caches there too;
- Redis (broker, progress, heartbeats, cancel flags): `REDIS_URL`;
- job registry (any SQLAlchemy URL): `DATABASE_URL`, by default an SQLite file in the data directory.

A URL's password may come from a file instead (`REDIS_PASSWORD_FILE`, `DATABASE_PASSWORD_FILE`: docker
compose's secrets under /run/secrets/), so that it is on no command line and in no environment: the
file's text (surrounding whitespace stripped, percent-encoded) becomes the password of a URL that has
none of its own.
"""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import quote, urlsplit, urlunsplit

from engine.paths import DEFAULT_DATA_DIR, data_dir

__all__ = ["DEFAULT_DATA_DIR", "DEFAULT_REDIS_URL", "data_dir", "database_url", "redis_url", "with_password_file"]

DEFAULT_REDIS_URL = "redis://127.0.0.1:6379/0"
REDIS_PASSWORD_FILE = "REDIS_PASSWORD_FILE"
DATABASE_PASSWORD_FILE = "DATABASE_PASSWORD_FILE"


def with_password_file(url: str, variable: str) -> str:
    """`url` with the password read from the file that environment `variable` names, if it names one
    and the URL has no password of its own (a URL that has one is returned as it is)."""
    path = os.environ.get(variable)
    parts = urlsplit(url)
    if not path or not parts.netloc or parts.password is not None:
        return url
    try:
        password = Path(path).read_text(encoding="utf-8").strip()
    except OSError as exc:
        raise RuntimeError(f"{variable}={path}: cannot read the password file ({exc.strerror})") from None
    if not password:
        raise RuntimeError(f"{variable}={path}: the password file is empty")
    userinfo, at, host = parts.netloc.rpartition("@")
    user = userinfo if at else ""
    return urlunsplit(parts._replace(netloc=f"{user}:{quote(password, safe='')}@{host}"))


def redis_url(override: str | None = None) -> str:
    url = override or os.environ.get("REDIS_URL") or DEFAULT_REDIS_URL
    return with_password_file(url, REDIS_PASSWORD_FILE)


def database_url(override: str | None = None, data: Path | None = None) -> str:
    """SQLAlchemy URL of the job registry: an SQLite file in the data directory by default."""
    url = override or os.environ.get("DATABASE_URL")
    if url:
        return with_password_file(url, DATABASE_PASSWORD_FILE)
    return f"sqlite:///{(data or data_dir()) / 'registry.sqlite'}"
