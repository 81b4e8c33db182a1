"""Pay the JIT compile of the engine kernels once, first (after pyqmc's test_a_compile_dummy).

The kernels are cached on disk (NUMBA_CACHE_DIR under NACRELAB_DATA_DIR), so this costs about a
minute on a cold cache and about a second afterwards; the other engine tests then measure only
their own work.
"""

from __future__ import annotations

import time

import numpy as np
from dem_helpers import make_sim

from engine.loading import LoadingRun


def test_compile_engine_kernels():
    t0 = time.perf_counter()
    sim = make_sim((4, 4, 4), strength=1e6)  # weak bonds: breaks and contacts compile too
    run = LoadingRun(sim, "x", "free", max_strain=0.02, strain_step_max=1e-4)
    run.advance(max_steps=200)
    sim.step(5)
    elapsed = time.perf_counter() - t0
    print(f"engine kernels compiled or loaded from cache in {elapsed:.1f} s")
    assert np.all(np.isfinite(sim.particles.position))
