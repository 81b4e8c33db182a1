"""NacreLab engine: bonded-particle DEM of brick-and-mortar composites (Radi et al., JMPS 2019).

This package imports no Numba at import time: `engine.spec` and `engine.analytic` are light modules
that the API and the CLI use to validate; `engine.run` loads the compiled kernels on first call.
"""

from __future__ import annotations

from typing import Any

# Sets NUMBA_CACHE_DIR (and the threading layer) before any engine module imports Numba: Numba reads
# its configuration once, at its own import, and the kernel modules import numba before they can
# import this (isort order). Without it the cache went to engine/__pycache__, not the data directory.
from engine import _numba_env  # noqa: F401  (no Numba import: environment variables only)

__version__ = "0.1.0"
ENGINE_VERSION = __version__


def run(spec: Any, progress: Any = None, checkpoint: Any = None) -> Any:
    """Run one validated simulation spec; see `engine.runner.run`."""
    from engine.runner import run as _run

    return _run(spec, progress=progress, checkpoint=checkpoint)
