"""engine.analytic: limits, identities and PHYSICS.md's check values of Eqs 11-15 and 24-30."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine import analytic as an


# ---- Eqs 11-15 ---------------------------------------------------------------------------------
def test_eq13_alpha_at_nu_02():
    # PHYSICS.md: Eq 13 at ν = 0.2 gives α = 0.233 (not the paper's 0.21).
    assert an.alpha_from_nu(0.2) == pytest.approx(0.396 / 1.70, rel=1e-12)
    assert an.alpha_from_nu(0.2) == pytest.approx(0.233, abs=5e-4)
    assert an.nu_from_alpha(an.alpha_from_nu(0.13)) == pytest.approx(0.13, rel=1e-12)


def test_eq13_unreachable_nu_names_the_range():
    with pytest.raises(ValueError, match="0.331"):
        an.alpha_from_nu(0.34)
    assert an.alpha_from_nu(0.33) > 0.0


def test_eq14_sigma_n_over_e_near_paper():
    # PHYSICS.md: Eq 14 gives σ_N/E ≈ 3.5-3.7 at Z_b·D = 4.34 (α between 0.21 and 0.233), not 3.33.
    for alpha in (0.21, an.alpha_from_nu(0.2)):
        r = an.sigma_n_over_e(4.34, alpha)
        assert 3.45 < r < 3.70
        assert r * an.e_over_sigma_n(4.34, alpha) == pytest.approx(1.0)


def test_eq15_matches_paper_2_12():
    assert 1.0 / an.strength_over_sigma_rc(4.34) == pytest.approx(2.12, abs=0.005)


def test_kumar_bond_parameters_scale_linearly():
    p = an.kumar_bond_parameters(4e11, 0.2, 5.3e9)
    q = an.kumar_bond_parameters(4e10, 0.2, 5.3e8)
    for key in ("sigma_n", "sigma_t", "sigma_rc"):
        assert p[key] == pytest.approx(10 * q[key])
    assert p["sigma_t"] == pytest.approx(p["alpha"] * p["sigma_n"])


# ---- Eqs 24-26 ---------------------------------------------------------------------------------
@pytest.mark.parametrize("beta", [0.05, 0.7, 3.0, 12.0, 80.0])
@pytest.mark.parametrize("k", [0.1, 0.25, 0.5])
def test_eq25_is_eq24_over_phi(beta, k):
    phi = 0.87
    assert an.begley_ratio(beta, k) == pytest.approx(an.barthelat_ratio(beta, k, phi) / phi, rel=1e-10)


def test_eq25_no_overflow_at_large_beta():
    # the closed form overflows beyond β ≈ 700; both branches agree with the identity form
    for beta in (299.0, 301.0, 5000.0):
        assert an.begley_ratio(beta, 0.3) == pytest.approx(an.barthelat_ratio(beta, 0.3, 0.5) / 0.5, rel=1e-9)


def test_rigid_tablet_limit_consistent_beta():
    # Rigid tablets, two shear springs in series per period (overlaps kL and (1-k)L, each sheared on
    # both faces of a tablet): E_x = φ² ρ² k(1-k) G_i/(1-φ), from the force balance over 2(t + t_i).
    rho, k, phi, ei, nu = 20.0, 0.3, 0.8, 1e9, 0.2
    gi = an.shear_modulus(ei, nu)
    expected = phi**2 * rho**2 * k * (1 - k) * gi / (1 - phi)
    et = 1e18  # E_i/E_t = 1e-9: β ≈ 0.01, the rigid limit to O(β²)
    beta = an.beta_shear_lag(rho, phi, et, ei, nu)
    assert beta < 0.02
    got = an.barthelat_ratio(beta, k, phi) * et
    assert got == pytest.approx(expected, rel=1e-3)  # O(β²) correction ~1e-4
    # the printed β is (1 - φ) times too small in this limit (PHYSICS.md)
    beta_p = an.beta_shear_lag_printed(rho, phi, et, ei, nu)
    assert an.barthelat_ratio(beta_p, k, phi) * et == pytest.approx(expected * (1 - phi), rel=1e-3)


def test_stiff_interface_limit_is_phi():
    # β → ∞: no shear compliance, only the tablets carry x load (empty end gaps): E_x → φ E_t.
    assert an.barthelat_ratio(1e4, 0.5, 0.9) == pytest.approx(0.9, rel=1e-3)
    assert an.begley_ratio(1e4, 0.5) == pytest.approx(1.0, rel=1e-3)


def test_e_x_monotone_in_overlap_ratio():
    vals = [an.barthelat_ratio(an.beta_shear_lag(20, 0.9, 1.0, 0.1, 0.2), k, 0.9) for k in (0.05, 0.1, 0.25, 0.5)]
    assert all(a < b for a, b in zip(vals, vals[1:], strict=False))


def test_ji_gao_printed_has_no_interface_modulus():
    assert an.ji_gao_ratio_printed(20, 0.9, 0.2) == pytest.approx(1 / ((1 / 0.9) * (1 + 8 / 400 * (0.1 / 0.9) * 1.2)))


# ---- Eqs 27-28 ---------------------------------------------------------------------------------
def _laminate_naive(et, nut, ei, nui, phi):
    """Slow reference: full 6x6 laminate homogenisation (layers normal to y), then 1/S_yy in x-y."""
    def c_iso(e, nu):
        lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
        c = np.zeros((6, 6))
        c[:3, :3] = lam
        c[range(3), range(3)] += 2 * mu
        c[3:, 3:] = np.eye(3) * mu
        return c
    cs, f = [c_iso(et, nut), c_iso(ei, nui)], [phi, 1 - phi]
    a, b = [0, 2, 4], [1, 3, 5]  # continuous strains (xx, zz, xz); continuous stresses (yy, yz, xy)
    sbb = sum(fk * np.linalg.inv(c[np.ix_(b, b)]) for fk, c in zip(f, cs, strict=True))
    kba = sum(fk * np.linalg.inv(c[np.ix_(b, b)]) @ c[np.ix_(b, a)] for fk, c in zip(f, cs, strict=True))
    cbb = np.linalg.inv(sbb)
    cba = cbb @ kba
    caa, cab = np.zeros((3, 3)), np.zeros((3, 3))
    for fk, c in zip(f, cs, strict=True):
        bi = np.linalg.inv(c[np.ix_(b, b)])
        cab += fk * c[np.ix_(a, b)] @ bi @ cbb
        caa += fk * (c[np.ix_(a, a)] + c[np.ix_(a, b)] @ bi @ (cba - c[np.ix_(b, a)]))
    ce = np.zeros((6, 6))
    ce[np.ix_(a, a)], ce[np.ix_(a, b)], ce[np.ix_(b, a)], ce[np.ix_(b, b)] = caa, cab, cba, cbb
    return 1.0 / np.linalg.inv(ce[np.ix_([0, 1], [0, 1])])[1, 1]


@pytest.mark.parametrize("phi", [0.1, 0.5, 0.75, 0.9, 0.99])
@pytest.mark.parametrize("ratio", [1e-3, 0.1, 1.0, 3.0])
def test_corrected_bertoldi_is_the_exact_laminate(phi, ratio):
    et, nu = 4e11, 0.2
    exact = _laminate_naive(et, nu, ratio * et, nu, phi)
    assert an.bertoldi_ratio(phi, et, ratio * et, nu) * et == pytest.approx(exact, rel=1e-10)
    assert an.laminate_transverse_modulus(phi, et, nu, ratio * et, nu) == pytest.approx(exact, rel=1e-10)


def test_laminate_with_two_poisson_ratios_matches_naive():
    assert an.laminate_transverse_modulus(0.7, 3e11, 0.25, 2e10, 0.1) == pytest.approx(
        _laminate_naive(3e11, 0.25, 2e10, 0.1, 0.7), rel=1e-10)


def test_homogeneous_laminate_is_plane_strain_modulus():
    # E_i = E_t: a homogeneous sample gives E/(1 - ν²) (PHYSICS.md, Eqs 22-23).
    for phi in (0.2, 0.9):
        assert an.bertoldi_ratio(phi, 1.0, 1.0, 0.2) == pytest.approx(1 / (1 - 0.04), rel=1e-12)
        assert an.bertoldi_ratio_printed(phi, 1.0, 1.0, 0.2) == pytest.approx(1 / (1 - 0.04), rel=1e-12)


def test_printed_bertoldi_falls_below_reuss():
    et, ei, nu, phi = 1.0, 0.1, 0.2, 0.9
    reuss = 1.0 / (phi / (et / (1 - nu**2)) + (1 - phi) / (ei / (1 - nu**2)))
    assert an.bertoldi_ratio_printed(phi, et, ei, nu) < reuss <= an.bertoldi_ratio(phi, et, ei, nu)


# ---- Eqs 29-30 ---------------------------------------------------------------------------------
def test_eq29_cap_and_critical_overlap():
    phi, s = 0.87, 1 / 6
    rc = an.critical_overlap(s)
    assert rc == pytest.approx(3.0)
    assert an.init_uniform_ratio(rc, phi, s) == pytest.approx(phi / 2)  # branches meet at (ρ0)_c
    assert an.init_uniform_ratio(10.0, phi, s) == pytest.approx(phi / 2)
    assert an.init_uniform_ratio(1.0, phi, s) == pytest.approx(phi / 6)
    assert an.init_uniform_ratio_printed(10.0, phi, s) == 0.5
    assert an.init_uniform_ratio_printed(an.critical_overlap_printed(s, phi), phi, s) == pytest.approx(0.5)


def test_eq30_tends_to_eq29_for_small_beta_and_is_below_it():
    rho, k, phi, s = 10.0, 0.25, 0.87, 1 / 6
    assert an.init_shear_lag_ratio(1e-6, rho, k, phi, s) == pytest.approx(an.init_uniform_ratio(k * rho, phi, s))
    for beta in (0.5, 2.0, 8.0):
        assert an.init_shear_lag_ratio(beta, rho, k, phi, s) < an.init_uniform_ratio(k * rho, phi, s)
    assert an.init_shear_lag_ratio_printed(1e-6, rho, k, s) == pytest.approx(min(k * rho * s, 0.5))


# ---- per spec ----------------------------------------------------------------------------------
def test_analytic_for_spec_keys_and_units():
    out = an.analytic_for_spec({"name": "x"})
    for key in ("E_x_barthelat", "E_x_begley", "E_y_bertoldi", "sigma_init_uniform", "sigma_init_shear_lag"):
        assert math.isfinite(out[key]) and math.isfinite(out[f"{key}_printed"])
        assert out[f"{key}_normalized"] == pytest.approx(out[key] / (4e11 if key.startswith("E") else 5.3e9))
    assert out["E_x_begley"] == pytest.approx(out["E_x_barthelat"] / 0.9)
    assert out["E_y_bertoldi"] == pytest.approx(out["E_y_laminate"])
    assert out["tablet_sigma_n_kumar"] == pytest.approx(4e11 * an.sigma_n_over_e(4.34, an.alpha_from_nu(0.2)))
    for key in an.NOTES:
        assert key in out


def test_analytic_for_spec_bulk():
    from engine.spec import validate_spec

    out = an.analytic_for_spec(validate_spec({"name": "b", "geometry": {"type": "bulk"},
                                              "discretization": {"particles": 7000}}))
    assert out["E_x_barthelat"] is None and out["E"] == 4e11
    assert out["E_plane_strain"] == pytest.approx(4e11 / 0.96)
