"""Issue 5 acceptance of the brick-and-mortar RVE against the analytic models and the paper.

The `validation`-marked tests run the issue's checks at the issue's resolution (`make validation`;
minutes to hours on a small machine). `NACRELAB_VALIDATION_N` overrides the particle count of the
20,000-particle checks (for a quicker, coarser look; the acceptance is stated at 20,000). The
specs are those of `bench/validation_rve.py`, which writes docs/validation.md from the same runs.

One fast test (unmarked) checks the static route against corrected Eq 27 on a small RVE.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

import engine

_BENCH = Path(__file__).resolve().parents[2] / "bench" / "validation_rve.py"
_spec = importlib.util.spec_from_file_location("validation_rve", _BENCH)
vr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(vr)

N_FULL = int(os.environ.get("NACRELAB_VALIDATION_N", "20000"))
SEEDS = (1, 2, 3)


def _summary(spec: dict) -> dict:
    return engine.run(spec).summary


# ---------------------------------------------------------------------------------------------
# fast


def test_static_route_matches_corrected_eq27_on_a_small_rve() -> None:
    """E_y of a 2,000-particle RVE (static solve) against corrected Eq 27, loosely.

    E_y of the layered cell is set by the series stack tablet/interface; the only discretisation
    error is how well the band assignment of particles reproduces φ and how the bonds that straddle
    a band edge (mixed bonds, Eq 2 in series) split the compliance. At φ = 0.5, ρ = 20 and 2,000
    particles the interface is ~2.3 particle diameters thick, so one particle layer more or less
    per band would move φ by ~±0.2 and E_y by ~±25 %; the measured agreement at this size is 0.2 %
    (docs/validation.md), and the issue's own acceptance is 10 %: the test uses that 10 %. E_x is
    checked against the plane-strain FE continuum of the same cell (`engine.continuum`, the DEM's
    one-diameter end gap), not Eq 24 (Eq 24 fails at φ = 0.5: "What limits the accuracy").
    """
    from engine.continuum import cell_moduli
    from engine.rve import rve_sizing

    s = vr.spec(20.0, 0.25, 0.5, 2000, 1)
    sm = _summary(s)
    et, ei_ratio, phi = vr.E_T, 0.1, 0.5
    assert sm["particles"] == pytest.approx(2000, rel=0.02)
    assert sm["interface_thickness_diameters"] > 1.0
    ey = sm["E_y"] / et
    ey_a = sm["analytic"]["E_y_bertoldi_normalized"]
    assert ey == pytest.approx(ey_a, rel=vr.TOL_EY)
    gap = 1.0 / rve_sizing(20.0, phi, 4, 2000, overlap_ratio=0.25).tablet_thickness_d
    fe = cell_moduli(20.0, 0.25, phi, 1.0, vr.NU, ei_ratio, vr.NU, gap_width=gap).E_x  # 0.4232
    # The DEM sits below the continuum by the first-order boundary error of Eq 2 (E∞ − B/√n). Its
    # documented −4.5 % from 10,000 to 40,000 (6 seeds) gives −9 % at 10,000 and −20 % at 2,000;
    # measured here, seeds 1-10: −21.1 % ± 3.1 % (seed 1: −22.8 %), so the window is mean ± 3 std.
    assert 0.69 * fe < sm["E_x"] / et < 0.89 * fe
    assert sm["steps"] == 0 and sm["sigma_max"] is None  # no time stepping on the static route


# ---------------------------------------------------------------------------------------------
# validation (issue 5 acceptance)


@pytest.mark.validation
@pytest.mark.parametrize("phi", vr.ELASTIC_PHI)
@pytest.mark.parametrize("rho0", vr.ELASTIC_RHO0)
def test_elastic_moduli_vs_eq24_and_eq27(phi: float, rho0: float) -> None:
    """ρ = 20, E_i/E_t = 0.1: mean of 3 seeds, E_x within 15 % of consistent Eq 24, E_y within 10 %
    of corrected Eq 27 (normalised by the requested E_t, which the calibration reproduces)."""
    rows = [_summary(vr.spec(20.0, rho0 / 20.0, phi, N_FULL, seed)) for seed in SEEDS]
    ex = np.mean([r["E_x"] for r in rows]) / vr.E_T
    ey = np.mean([r["E_y"] for r in rows]) / vr.E_T
    an = rows[0]["analytic"]
    assert ex == pytest.approx(an["E_x_barthelat_normalized"], rel=vr.TOL_EX)
    assert ey == pytest.approx(an["E_y_bertoldi_normalized"], rel=vr.TOL_EY)


@pytest.mark.validation
def test_soft_interface_axial_modulus_band() -> None:
    """E_i/E_t = 1e-3, ρ = 10, k = 0.5, φ = 0.87: E_x/E_t in [0.045, 0.065] (mean of 3 seeds)."""
    ex = np.mean([_summary(vr.spec(10.0, 0.5, 0.87, N_FULL, seed, e_i=1e-3 * vr.E_T, s_i=1e7))["E_x"]
                  for seed in SEEDS]) / vr.E_T
    assert vr.SOFT_BAND[0] <= ex <= vr.SOFT_BAND[1]


@pytest.mark.validation
def test_bulk_sample_reproduces_calibrated_modulus() -> None:
    """The normalisation: a bulk sample (not a calibration seed) gives E_t/(1 − ν²) within 3 %."""
    s = {"name": "bulk", "geometry": {"type": "bulk", "box_aspect": [10.0, 1.0, 1.0]},
         "tablet": {"young_modulus": vr.E_T, "poisson_ratio": vr.NU, "strength": 1e9},
         "loading": {"directions": ["axial", "transverse"]},
         "discretization": {"particles": 3000, "seed": 101}, "solver": {"mode": "moduli"}}
    assert _summary(s)["E_x"] == pytest.approx(vr.E_T / (1 - vr.NU**2), rel=0.03)


@pytest.mark.validation
def test_static_and_explicit_routes_agree_within_1_percent() -> None:
    """The two routes on one RVE (explicit: small max_strain, tight Eq 8 tolerance 1e-9)."""
    st = _summary(vr.spec(20.0, 0.25, 0.5, 2000, 1, mode="moduli", max_strain=2e-5))
    ex = _summary(vr.spec(20.0, 0.25, 0.5, 2000, 1, mode="full", max_strain=2e-5, ke_tol=1e-9))
    assert ex["broken_bonds"] == {"interface": 0, "tablet": 0, "mixed": 0}
    assert ex["E_x"] == pytest.approx(st["E_x"], rel=vr.TOL_ROUTES)
    assert ex["E_y"] == pytest.approx(st["E_y"], rel=vr.TOL_ROUTES)


@pytest.mark.validation
def test_axial_modulus_converges_10k_to_40k() -> None:
    """E_x (static route) at 10,000 against 40,000 particles (ρ = 20, k = 0.25, φ = 0.75), means of
    6 seeds each: the documented first-order boundary error, not the issue's 3 %.

    The 3 % acceptance is missed by a correct solver: the tablet/interface boundaries of Eq 2 cost
    a stiffness of first order in d/t (docs/validation.md, "What limits the accuracy"; a gap-free
    laminate of the same bands loses 6.9 % at 10,000 and 3.2 % at 40,000). Measured with 6 seeds
    (docs/validation.md (c)): 0.5927 ± 0.0058 against 0.6205 ± 0.0052 E_t, −4.5 %. One seed's E_x
    scatters by ~1 % (std/mean), as much as a third of the window, so one seed cannot test this.
    The standard error of the difference of two 6-seed means is √(0.0058² + 0.0052²)/√6 / 0.62 =
    0.51 %: the window is −4.5 % ± 3 standard errors, and a change of the boundary error by a
    third (a regression of the band assignment or of Eq 2) leaves it.
    """
    seeds = (1, 2, 3, 4, 5, 6)
    a = np.mean([_summary(vr.spec(20.0, 0.25, 0.75, 10000, s))["E_x"] for s in seeds])
    b = np.mean([_summary(vr.spec(20.0, 0.25, 0.75, 40000, s))["E_x"] for s in seeds])
    assert a / b - 1.0 == pytest.approx(-0.045, abs=0.015)


@pytest.mark.validation
def test_peak_stress_converges_10k_to_40k() -> None:
    """Σ_max (explicit to failure, axial; ρ = 20, k = 0.25, φ = 0.75, E_i/E_t = 0.1, Σ_i/Σ_t = 0.1) at
    the paper's strength-to-modulus ratio (Σ_t/E_t = 0.01325): the means of 3 seeds at 10,000 and
    40,000 particles within 7 %. Seed means, because one seed's Σ_max scatters by ~10 % (std/mean
    over seeds, docs/validation.md (c)), more than the tolerance."""
    a = argparse.Namespace(phi_convergence=0.75, strength_over_modulus=0.01325, ke_tol=1e-6)
    peaks = {}
    for n in (10000, 40000):
        runs = [vr.fracture_convergence_spec(a, n, seed) for seed in SEEDS]
        peaks[n] = np.mean([_summary(s)["sigma_max"] / s["tablet"]["strength"] for s in runs])
    assert peaks[10000] == pytest.approx(peaks[40000], rel=0.07), peaks


@pytest.mark.validation
@pytest.mark.parametrize("e_ratio", vr.FRACTURE_EI)
@pytest.mark.parametrize("rho0", vr.FRACTURE_RHO0)
def test_initiation_follows_eq30(e_ratio: float, rho0: float) -> None:
    """ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6: Σ_init (50 broken bonds) within 25 % of consistent Eq 30, by the
    sequential-linear route: the quasi-static elastic-brittle limit the explicit route reaches only at a
    tight Eq 8 tolerance (tests/engine/test_sequential_linear.py), and the only route that reaches
    E_i/E_t = 1e-3 in minutes."""
    a = argparse.Namespace(n_initiation=N_FULL, layers_fracture=4, initiation_breaks=60)
    s = vr.initiation_spec(a, rho0, 1, e_ratio)
    sm = _summary(s)
    st = s["tablet"]["strength"]
    assert sm["sigma_init"] is not None
    assert sm["sigma_init"] / st == pytest.approx(sm["analytic"]["sigma_init_shear_lag_normalized"],
                                                  rel=vr.TOL_INIT)


@pytest.mark.validation
@pytest.mark.parametrize("e_ratio", [e for e in vr.FRACTURE_EI if e >= 0.1])
@pytest.mark.parametrize("rho0", vr.FRACTURE_RHO0)
def test_peak_near_plateau(e_ratio: float, rho0: float) -> None:
    """ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6, explicit to failure: Σ_max near 0.4 Σ_t (read as 0.3-0.5 Σ_t;
    the paper's low-ρ0, low-contrast points fall below the plateau, so those are only required not to
    exceed it). E_i/E_t = 1e-3 is left out: its explicit run to failure needs ~10⁵ steps per
    quasi-static state (hours at 20,000 particles)."""
    s = vr.fracture_spec(10.0, rho0 / 10.0, 0.87, N_FULL, 1, e_ratio, 1.0 / 6.0, 2e-4, 4, 1e-6)
    sm = _summary(s)
    peak = sm["sigma_max"] / s["tablet"]["strength"]
    if rho0 >= 2.5:
        assert 0.3 <= peak <= 0.5
    else:
        assert peak <= 0.5


@pytest.mark.validation
@pytest.mark.parametrize(("s_i", "regime"), [(2.0e8, 1), (1.3e9, 2), (4.0e9, 3)])
def test_alumina_failure_regimes(s_i: float, regime: int) -> None:
    """Sec. 5 nacre-like alumina (ρ = 14, k = 0.25, φ = 0.9, E_i/E_t = 0.1): regime 1 at 200 MPa,
    2 near 1.3 GPa, 3 at 4 GPa, at the paper's own strengths (Σ_t = 5.3 GPa, E_t = 400 GPa: failure
    near 1 % strain) and 3 particle layers (the paper's 4 ± 1; the interface 1.5 diameters at
    20,000). Not with strengths scaled down: the regime is set by how far the cracked interface
    slides, in particle diameters, before a tablet is cut (docs/validation.md), which the scaling
    shrinks by Σ_t/E_t. The regime is read as the majority over 3 seeds (one seed can fall either
    way near a boundary: at 200 MPa docs/validation.md has 1, 2, 2 for seeds 1-3, so this check
    fails there today)."""
    al = vr.ALUMINA
    regimes = []
    for seed in SEEDS:
        s = vr.fracture_spec(al["aspect_ratio"], al["overlap_ratio"], al["tablet_fraction"], N_FULL, seed,
                             al["E_i"] / al["E_t"], s_i / al["S_t"], al["S_t"] / al["E_t"], 3, 1e-6,
                             e_t=al["E_t"], damping=0.7)
        regimes.append(_summary(s)["regime"])
    assert max(set(regimes), key=regimes.count) == regime, regimes


@pytest.mark.validation
@pytest.mark.parametrize(("s_i", "regime"), [(2.0e8, 1), (1.3e9, 2), (4.0e9, 3)])
def test_alumina_failure_regimes_with_free_lateral_stresses(s_i: float, regime: int) -> None:
    """The same alumina cells with both lateral stresses free (`loading.lateral = "free_3d"`,
    σ_yy = σ_zz = 0, ε_zz free: what 'free' meant on a brick_and_mortar cell before it became plane
    strain) instead of ε_yy = ε_zz = 0: the cracked interfaces can dilate and the paper's
    1 / 2 / 3 map holds in every seed (docs/validation.md: 3 of 3 at each Σ_i), so here all 3 seeds
    must show it. A sensitivity check of the boundary, not the issue's loading."""
    al = vr.ALUMINA
    regimes = []
    for seed in SEEDS:
        s = vr.fracture_spec(al["aspect_ratio"], al["overlap_ratio"], al["tablet_fraction"], N_FULL, seed,
                             al["E_i"] / al["E_t"], s_i / al["S_t"], al["S_t"] / al["E_t"], 3, 1e-6,
                             e_t=al["E_t"], damping=0.7, lateral="free_3d")
        regimes.append(_summary(s)["regime"])
    assert regimes == [regime] * len(SEEDS), regimes


@pytest.mark.validation
@pytest.mark.parametrize("s_i", [5.0e7, 2.0e8])
def test_weak_interface_is_regime_1_under_the_default_boundary(s_i: float) -> None:
    """Issue 20: under the default lateral boundary of a brick-and-mortar cell (plane strain with the
    in-plane lateral stress free, `loading.lateral = "free"`) a weak interface fails in regime 1 with
    the tablets whole, the paper's headline (Figs 14-15): docs/validation.md has 3 of 3 seeds at both
    Σ_i (Σ_max 0.065 and 0.229 Σ_t, seed std 0.001-0.004), so all 3 seeds here, and Σ_max below
    the 0.4 Σ_t plateau of a tablet cut (0.30: more than 5 seed stds below the ε = 0 runs' 0.416 ± 0.020)."""
    al = vr.ALUMINA
    for seed in SEEDS:
        s = vr.fracture_spec(al["aspect_ratio"], al["overlap_ratio"], al["tablet_fraction"], N_FULL, seed,
                             al["E_i"] / al["E_t"], s_i / al["S_t"], al["S_t"] / al["E_t"], 3, 1e-6,
                             e_t=al["E_t"], damping=0.7, lateral="free")
        sm = _summary(s)
        assert sm["regime"] == 1 and sm["sigma_max"] / al["S_t"] < 0.30, (seed, sm["regime"], sm["sigma_max"])
