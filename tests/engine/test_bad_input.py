"""Bad input raises SetupError before running; a blow-up raises SimulationError with the step and
the offending bond, never a silent NaN."""

from __future__ import annotations

import numpy as np
import pytest
from dem_helpers import SIGMA_N, SIGMA_T, STRENGTH, R, lattice_packing

from engine.errors import SetupError, SimulationError
from engine.loading import LoadingRun
from engine.simulation import Simulation


@pytest.fixture(scope="module")
def packing():
    return lattice_packing((4, 4, 4))


def build(p, **over):
    x, r, box, pairs = (a.copy() for a in p)
    nb = len(pairs)
    kw = dict(position=x, radius=r, box=box, pairs=pairs, sigma_n=np.full(nb, SIGMA_N),
              sigma_t=np.full(nb, SIGMA_T), strength=np.full(nb, STRENGTH))
    kw.update(over)
    return Simulation(**kw)


def test_nan_position(packing):
    x = packing[0].copy()
    x[5, 1] = np.nan
    with pytest.raises(SetupError, match="position: non-finite value .* index 5"):
        build(packing, position=x)


def test_negative_stiffness(packing):
    sn = np.full(len(packing[3]), SIGMA_N)
    sn[3] = -1.0
    with pytest.raises(SetupError, match="sigma_n: .* bond 3"):
        build(packing, sigma_n=sn)


def test_nan_strength(packing):
    sr = np.full(len(packing[3]), STRENGTH)
    sr[0] = np.nan
    with pytest.raises(SetupError, match="strength: NaN at bond 0"):
        build(packing, strength=sr)


def test_overlapping_cell(packing):
    x, r, box, pairs = packing
    with pytest.raises(SetupError, match="box: .* overlaps its periodic images"):
        build(packing, box=np.array([3 * R, box[1], box[2]]), position=x % [3 * R, box[1], box[2]])


def test_particle_outside_box(packing):
    x = packing[0].copy()
    x[2, 0] = packing[2][0] * 1.01
    with pytest.raises(SetupError, match="particle 2 .* outside the box"):
        build(packing, position=x)


def test_dt_above_limit(packing):
    sim = build(packing)
    with pytest.raises(SetupError, match="above the stability limit"):
        build(packing, dt=1.01 * sim.dt_critical)
    build(packing, dt=0.99 * sim.dt_critical)  # just below is accepted


def test_bad_loading_parameters(packing):
    sim = build(packing)
    with pytest.raises(SetupError, match="direction"):
        LoadingRun(sim, direction="w")
    with pytest.raises(SetupError, match="lateral"):
        LoadingRun(sim, lateral="loose")


def test_blow_up_raises_simulation_error(packing):
    sim = build(packing, damping=0.0)
    sim.dt = 3.0 * sim.dt_critical  # bypass the setup check: an unstable integration
    rng = np.random.default_rng(0)
    sim.set_velocities(rng.normal(size=(sim.n, 3)) * 1e-3)
    with pytest.raises(SimulationError) as err:
        sim.step(5000)
    assert err.value.step > 0 and 0 <= err.value.bond < sim.nb
    assert "runaway" in str(err.value) or "non-finite" in str(err.value)


def test_nonfinite_force_names_the_bond(packing):
    sim = build(packing)
    sim.bonds.params[7, 3] = np.nan  # corrupt one bond's k_n after setup
    sim.particles.position[sim.bonds.pairs[7, 1], 0] += 1e-3 * R  # so that it is loaded
    with pytest.raises(SimulationError, match=r"bond 7 .*\(step 1, bond 7\)") as err:
        sim.step(10)
    assert err.value.bond == 7 and err.value.step == 1
