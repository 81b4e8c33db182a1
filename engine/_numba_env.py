"""Numba environment, set before the first `import numba` of any kernel module.

Compiled kernels are cached (`cache=True`) in `<data dir>/numba_cache`, so a worker or a test run
pays the compile once. The threading layer prefers OpenMP and falls back to the workqueue; workers
never fork after Numba started its threads (see worker/celery_app.py).
"""

from __future__ import annotations

import os

from engine.paths import data_dir


def configure() -> None:
    if "NUMBA_CACHE_DIR" not in os.environ:
        cache = data_dir() / "numba_cache"
        cache.mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(cache)
    os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")


configure()
