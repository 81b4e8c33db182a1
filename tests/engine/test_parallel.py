"""Serial and parallel runs give bit-identical results (1 thread vs 2 threads), with bonds
breaking and contacts forming; checkpoint and resume is bit-identical too.

Exact equality (no tolerance): every reduction is a fixed-chunk partial summed in index order,
every prange iteration writes only its own rows, and breaks are flagged then applied.
"""

from __future__ import annotations

import numba
import numpy as np
from dem_helpers import make_sim

from engine import config
from engine.loading import LoadingRun

FIELDS = ("particles.position", "particles.velocity", "particles.omega", "bonds.history", "bonds.load",
          "bonds.broken", "sim.stress_tensor", "sim.acc", "curve.stress")


def loaded(threads, steps, serial_below=0):
    old = config.SERIAL_BELOW
    config.SERIAL_BELOW = serial_below  # force the parallel kernel even for a small sample
    numba.set_num_threads(threads)
    try:
        sim = make_sim((13, 12, 12), strength=1.5e9)  # 1872 particles, > 1 chunk of each kind
        run = LoadingRun(sim, "x", "fixed", max_strain=0.05, strain_step_max=2e-5, strain_step_initial=2e-5,
                         ke_tolerance=1e-3, record_every=25)
        run.advance(max_steps=steps)
        return run
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        config.SERIAL_BELOW = old


def test_serial_equals_parallel():
    # tests/conftest.py sets NUMBA_NUM_THREADS >= 2 (threads may outnumber cores), so this always runs
    assert numba.config.NUMBA_NUM_THREADS >= 2, "the serial/parallel comparison needs 2 Numba threads"
    a = loaded(1, 600).get_state()
    b = loaded(2, 600).get_state()
    c = loaded(1, 600, serial_below=10**9).get_state()  # the serial build of the kernel
    assert a["bonds.broken"].sum() > 0  # breaks happened in the window
    for k in FIELDS:
        assert np.array_equal(a[k], b[k]), k
        assert np.array_equal(a[k], c[k]), k


def test_checkpoint_resume_bit_identical():
    straight = loaded(2, 600)
    half = loaded(2, 300)
    resumed = LoadingRun.from_state(half.get_state())
    resumed.advance(max_steps=300)
    a, b = straight.get_state(), resumed.get_state()
    assert a["bonds.broken"].sum() > 0
    for k in FIELDS + ("contacts.history", "curve.strain", "sim.ctrl", "bonds.broken_at_strain"):
        assert np.array_equal(a[k], b[k], equal_nan=True), k
