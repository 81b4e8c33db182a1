"""Where the engine keeps its caches (packings, compiled kernels): the data directory.

The one rule for it, used by the engine and by every service part that shares the installation:
a flag (`override`), else `NACRELAB_DATA_DIR`, else `~/.local/share/nacrelab`. Stdlib only: it is
read before Numba is imported (`engine._numba_env`).
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_DATA_DIR = Path.home() / ".local" / "share" / "nacrelab"


def data_dir(override: str | os.PathLike[str] | None = None, create: bool = True) -> Path:
    """The data directory [path], created if missing (unless `create` is False)."""
    path = Path(override or os.environ.get("NACRELAB_DATA_DIR") or DEFAULT_DATA_DIR).expanduser()
    if create:
        path.mkdir(parents=True, exist_ok=True)
    return path.resolve()
