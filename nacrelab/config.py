"""Configuration shared by every subcommand: flags, else environment variables, else defaults.

`NACRELAB_DATA_DIR` (registry, results, caches), `REDIS_URL`, `DATABASE_URL` mean the same thing
for `serve`, `worker`, `user add`, `simulate`, so that they agree on one installation.
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_DATA_DIR = Path.home() / ".local" / "share" / "nacrelab"
DEFAULT_REDIS_URL = "redis://127.0.0.1:6379/0"


def data_dir(override: str | os.PathLike[str] | None = None) -> Path:
    """The data directory (created if missing): flag, else `NACRELAB_DATA_DIR`, else the default."""
    path = Path(override or os.environ.get("NACRELAB_DATA_DIR") or DEFAULT_DATA_DIR).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    return path.resolve()


def redis_url(override: str | None = None) -> str:
    return override or os.environ.get("REDIS_URL") or DEFAULT_REDIS_URL


def database_url(override: str | None = None, data: Path | None = None) -> str:
    """SQLAlchemy URL of the job registry: an SQLite file in the data directory by default."""
    url = override or os.environ.get("DATABASE_URL")
    if url:
        return url
    return f"sqlite:///{(data or data_dir()) / 'registry.sqlite'}"
