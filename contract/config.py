"""Where an installation keeps its state, the same for every process of it (API, workers, CLI), so
that `serve`, `worker` and `user add` agree: a flag (`override`), else the environment, else a default.

- data directory (registry, results, caches): `NACRELAB_DATA_DIR`; the engine's rule
  (`engine.paths.data_dir`), because the engine keeps its packing and compile caches there too;
- Redis (broker, progress, heartbeats, cancel flags): `REDIS_URL`;
- job registry (any SQLAlchemy URL): `DATABASE_URL`, by default an SQLite file in the data directory.
"""

from __future__ import annotations

import os
from pathlib import Path

from engine.paths import DEFAULT_DATA_DIR, data_dir

__all__ = ["DEFAULT_DATA_DIR", "DEFAULT_REDIS_URL", "data_dir", "database_url", "redis_url"]

DEFAULT_REDIS_URL = "redis://127.0.0.1:6379/0"


def redis_url(override: str | None = None) -> str:
    return override or os.environ.get("REDIS_URL") or DEFAULT_REDIS_URL


def database_url(override: str | None = None, data: Path | None = None) -> str:
    """SQLAlchemy URL of the job registry: an SQLite file in the data directory by default."""
    url = override or os.environ.get("DATABASE_URL")
    if url:
        return url
    return f"sqlite:///{(data or data_dir()) / 'registry.sqlite'}"
