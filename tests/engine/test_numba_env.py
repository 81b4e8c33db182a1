"""The compiled-kernel cache follows the data directory (engine/_numba_env.py)."""

import os
import subprocess
import sys


def test_numba_cache_goes_to_the_data_directory(tmp_path):
    """Numba reads NUMBA_CACHE_DIR once, at its own import; the kernel modules import numba first,
    so the package sets the variable. It used to be set too late and the cache went to
    engine/__pycache__ (read-only in a container image, shared between data directories)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["NACRELAB_DATA_DIR"] = str(tmp_path)
    code = ("import engine.integrate as K, numba; "
            "print(numba.config.CACHE_DIR); print(K.run_steps._cache._cache_path)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         timeout=300).stdout.split("\n")
    want = str(tmp_path / "numba_cache")
    assert out[0] == want and out[1].startswith(want), out
