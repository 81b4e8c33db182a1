"""Numba environment, set before the first `import numba` of any kernel module.

Compiled kernels are cached (`cache=True`) in `<data dir>/numba_cache`, so a worker or a test run
pays the compile once. The threading layer prefers OpenMP and falls back to the workqueue; workers
never fork after Numba started its threads (see worker/celery_app.py).
"""

from __future__ import annotations

import os

from engine.paths import data_dir

#: a NUMBA_CACHE_DIR the user set is kept; otherwise it follows the data directory
USER_CACHE_DIR = "NUMBA_CACHE_DIR" in os.environ


def configure() -> None:
    """Set NUMBA_CACHE_DIR to `<data dir>/numba_cache` (unless the user set it) and the threading layer.

    Runs at import, and again from a command that sets NACRELAB_DATA_DIR from its `--data` flag after
    the engine was imported (before any kernel imports Numba, which reads its settings once)."""
    if not USER_CACHE_DIR:
        cache = data_dir() / "numba_cache"
        cache.mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(cache)
    os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")


configure()
