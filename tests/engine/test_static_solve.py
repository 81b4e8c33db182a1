"""Direct static solve of the intact bond network (engine/static_solve.py).

Closed forms first (one bond: Eqs 3-6; a simple-cubic lattice), then a random packing of the
engine's generator (isotropy, Love stress = energy route, CG = direct, Eqs 22-23 on a homogeneous
sample), then agreement with the explicit quasi-static engine.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.static_solve import (
    AMG_ABOVE,
    AMG_ABOVE_STIFF,
    BondNetwork,
    auto_solver,
    bond_stiffness_matrix,
    elastic_response,
    first_break_stress,
    isotropic_projection,
    loading_response,
    rve_moduli,
    youngs_modulus_and_poisson,
)

SIGMA_N = 2.0e9  # [Pa]
R = 1.0e-6  # [m]


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1 = np.cross(n, [0.3, 0.5, 0.8])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


# ---------------------------------------------------------------------------------------------
# One bond: Eqs 3-6
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("lever", ["scaled", "radius"])
def test_two_particle_bond_is_eqs_3_to_6(lever: str) -> None:
    r_i, r_j = 0.9 * R, 1.1 * R
    rs = r_i * r_j / (r_i + r_j)  # Eq 1
    sn, st = SIGMA_N, 0.3 * SIGMA_N
    n = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    x_i = np.array([1.0, 2.0, 3.0]) * R
    x_j = x_i + 1.04 * (r_i + r_j) * n  # a bonded pair with a gap (κ = 1.075 allows 7.5%)
    K = bond_stiffness_matrix(x_i, x_j, r_i, r_j, sn, st, lever=lever)
    assert np.allclose(K, K.T, rtol=0, atol=1e-12 * np.abs(K).max())
    t1, _ = _frame(n)
    d = 1e-9  # [m]

    def load(q: np.ndarray) -> np.ndarray:  # forces and moments on (i, j)
        return -K @ q

    # Eq 3: stretching j along n by d pulls j back with k_n d.
    q = np.zeros(12)
    q[6:9] = d * n
    f = load(q)
    assert np.allclose(f[6:9], -4 * sn * rs * d * n, rtol=1e-12, atol=0)
    assert np.allclose(f[0:3], +4 * sn * rs * d * n, rtol=1e-12, atol=0)
    # Eq 4: a tangential translation of j gives k_t d against it.
    q = np.zeros(12)
    q[6:9] = d * t1
    assert np.allclose(load(q)[6:9], -4 * st * rs * d * t1, rtol=1e-12, atol=0)
    # Eq 5: a relative twist θ about n gives M_N = 8 σ_T R*³ θ.
    th = 1e-4
    q = np.zeros(12)
    q[9:12] = th * n
    assert np.allclose(load(q)[9:12], -8 * st * rs**3 * th * n, rtol=1e-12, atol=0)
    # Eq 6: rotate j by θ about t1 (θ_i = 0). Its contact point (lever arm a_j) slides by
    # δ_T = a_j n × θ t1, so the moment on j is the bending moment −4σ_N R*³ θ t1 plus the lever
    # moment of the Eq 4 force, and the force on j is −k_t δ_T.
    q = np.zeros(12)
    q[9:12] = th * t1
    f = load(q)
    a_j = r_j if lever == "radius" else r_j * 1.04
    f_j = -4 * st * rs * a_j * np.cross(n, q[9:12])
    m_j = -4 * sn * rs**3 * th * t1 + np.cross(-a_j * n, f_j)
    assert np.allclose(f[6:9], f_j, rtol=1e-10, atol=0)
    assert np.allclose(f[9:12], m_j, rtol=1e-10, atol=1e-30)


def test_rigid_rotation_strains_nothing_with_the_engine_lever_arms() -> None:
    # PHYSICS.md objectivity: with a_i + a_j = |l| (bond_law.py's P_FRAC) a small rigid rotation
    # of a non-touching bonded pair gives no force; contact points on the sphere surfaces do not.
    r_i, r_j = R, 1.05 * R
    n = np.array([0.0, 0.6, 0.8])
    x_i = np.zeros(3)
    x_j = 1.07 * (r_i + r_j) * n
    w = np.array([1e-4, -2e-4, 3e-4])
    q = np.concatenate([np.cross(w, x_i), w, np.cross(w, x_j), w])
    Ks = bond_stiffness_matrix(x_i, x_j, r_i, r_j, SIGMA_N, 0.2 * SIGMA_N, lever="scaled")
    Kr = bond_stiffness_matrix(x_i, x_j, r_i, r_j, SIGMA_N, 0.2 * SIGMA_N, lever="radius")
    # Force scale: k_t times the contact-point motion |w||l| of the rotation.
    scale = 4 * 0.2 * SIGMA_N * (r_i * r_j / (r_i + r_j)) * np.linalg.norm(w) * np.linalg.norm(x_j)
    assert np.abs((Ks @ q)[6:9]).max() < 1e-10 * scale  # round-off only
    assert np.abs((Kr @ q)[6:9]).max() > 1e-2 * scale  # the 7% gap: (|l| − R_i − R_j)/|l| ≈ 0.065


# ---------------------------------------------------------------------------------------------
# Simple-cubic lattice: closed form
# ---------------------------------------------------------------------------------------------

def _simple_cubic(m: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    a = 2 * R  # touching spheres; κ = 1.075 bonds the 6 nearest neighbours only (√2·2R > 2.15R)
    g = (np.arange(m) + 0.5) * a
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    idx = np.arange(m**3).reshape(m, m, m)
    pairs = []
    for ax in range(3):
        nb = np.roll(idx, -1, axis=ax)
        pairs.append(np.stack([idx.ravel(), nb.ravel()], 1))
    pairs = np.sort(np.concatenate(pairs), axis=1)
    return pos, np.full(m**3, R), np.full(3, m * a), pairs


@pytest.mark.parametrize("alpha", [0.1, 0.6])
@pytest.mark.parametrize("solver", ["cg", "direct", "amg"])
def test_simple_cubic_lattice_closed_form(alpha: float, solver: str) -> None:
    """Equal spheres (radius R) on a simple-cubic lattice of spacing a = 2R, bonds to the six
    nearest neighbours (R* = R/2, k_n = 4σ_N R* = 2σ_N R, k_t = 2σ_T R).

    Tension along x: one x-bond per cell a³ carries k_n ε a, the y- and z-bonds see no affine
    relative displacement, so Σ_xx = k_n ε/a, Σ_yy = Σ_zz = 0: C11 = k_n/(2R) = σ_N, C12 = 0, so
    with lateral stresses free E = k_n/(2R) = σ_N and ν = 0 for any α. Shear γ_xy: the x- and
    y-bonds each slide by ε_xy a and, by the lattice symmetry, no particle rotates: energy per cell
    k_t ε_xy² a², so C66 = k_t/(2a) = σ_T/2.
    """
    pos, rad, box, pairs = _simple_cubic()
    C = elastic_response(pos, rad, box, pairs, SIGMA_N, alpha * SIGMA_N, solver=solver)
    expect = np.diag([SIGMA_N] * 3 + [alpha * SIGMA_N / 2] * 3)
    # CG stops at relative residual 1e-10: C is then exact to ~1e-10 of its norm.
    assert np.allclose(C, expect, rtol=0, atol=1e-8 * SIGMA_N)
    E, nu = youngs_modulus_and_poisson(C)
    assert E == pytest.approx(SIGMA_N, rel=1e-8) and abs(nu) < 1e-8
    ex, ey = rve_moduli(C)
    assert ex == pytest.approx(SIGMA_N, rel=1e-8) and ey == pytest.approx(SIGMA_N, rel=1e-8)


def test_a_detached_cluster_is_dropped() -> None:
    # A dimer bonded only to itself carries no macroscopic stress and has rigid modes: the solve
    # keeps the spanning cluster only, and C is that of the lattice alone.
    pos, rad, box, pairs = _simple_cubic()
    n = len(pos)
    pos = np.vstack([pos, [[2 * R, 2 * R, 2 * R], [4.1 * R, 2 * R, 2 * R]]])
    rad = np.append(rad, [R, R])
    pairs = np.vstack([pairs, [[n, n + 1]]])
    net = BondNetwork(pos, rad, box, pairs, SIGMA_N, 0.3 * SIGMA_N)
    assert net.n_dropped_bonds == 1 and net.n_active == n
    assert np.allclose(net.C, np.diag([SIGMA_N] * 3 + [0.15 * SIGMA_N] * 3), rtol=0, atol=1e-8 * SIGMA_N)


def test_isotropic_formulas() -> None:
    # Eqs 22-23 on an exactly isotropic C give the plane-strain modulus E/(1 − ν²).
    E, nu = 3.0e11, 0.2
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    C = np.zeros((6, 6))
    C[:3, :3] = lam
    C += np.diag([2 * mu] * 3 + [mu] * 3)
    e3, n3 = youngs_modulus_and_poisson(C, "y")
    assert e3 == pytest.approx(E, rel=1e-12) and n3 == pytest.approx(nu, rel=1e-12)
    ex, ey = rve_moduli(C)
    assert ex == pytest.approx(E / (1 - nu**2), rel=1e-12) and ey == pytest.approx(ex, rel=1e-12)
    iso = isotropic_projection(C)
    assert iso["E"] == pytest.approx(E, rel=1e-12) and iso["anisotropy"] < 1e-12


# ---------------------------------------------------------------------------------------------
# Random packing from the engine's generator
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def packing():
    from engine.packing import make_packing

    return make_packing(1000, seed=2)


@pytest.fixture(scope="module")
def network(packing) -> BondNetwork:
    return BondNetwork(packing.position, packing.radius, packing.box, packing.pairs, SIGMA_N, 0.21 * SIGMA_N)


def test_random_packing_is_isotropic(network: BondNetwork) -> None:
    C = network.C
    iso = isotropic_projection(C)
    # Measured at n = 1000 over seeds 1-3: relative distance to the closest isotropic tensor
    # 0.025-0.031, directional E within ±5%. A packing average fluctuates as 1/√n; 0.08 (about
    # 3× the measured spread) fails for a real directional bias, not for an unlucky seed.
    assert iso["anisotropy"] < 0.08
    ex = [youngs_modulus_and_poisson(C, d)[0] for d in "xyz"]
    assert max(ex) / min(ex) < 1.15
    # The normal-shear coupling (Voigt C[:3, 3:]) of an isotropic solid vanishes.
    assert np.abs(C[:3, 3:]).max() < 0.05 * C[0, 0]
    # ν near the paper's 0.2 at α = 0.21 (Table 1): a check of the bond model, loose for n.
    assert 0.17 < iso["nu"] < 0.24


def test_love_stress_equals_energy_route(network: BondNetwork) -> None:
    # Eq 9 summed over the bond forces at equilibrium equals C e (dU/dε): the fluctuation solve
    # is converged and the stress sign is tension positive.
    for direction, lateral in (("x", "fixed"), ("y", "free")):
        e, s = loading_response(network.C, direction, lateral)
        love = network.love_stress(e)
        voigt = np.array([love[a, b] for a, b in ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))])
        # CG to relative residual 1e-10: both routes agree to ~1e-8 of the axial stress.
        assert np.allclose(voigt, s, rtol=0, atol=1e-7 * abs(s).max())
        # Moment balance with a_i + a_j = |l| makes the Love stress symmetric.
        assert np.abs(love - love.T).max() < 1e-7 * abs(s).max()


def test_cg_equals_direct(packing) -> None:
    args = (packing.position, packing.radius, packing.box, packing.pairs, SIGMA_N, 0.5 * SIGMA_N)
    c_cg = elastic_response(*args, solver="cg", columns=(0, 1, 2))
    c_lu = elastic_response(*args, solver="direct", columns=(0, 1, 2))
    # The condensed stiffness error is quadratic in the CG error (tolerance 1e-10): 1e-8 is loose.
    assert np.allclose(c_cg[:3], c_lu[:3], rtol=0, atol=1e-8 * SIGMA_N)
    assert np.isnan(c_cg[3, 3])  # the shear-shear block was not solved


@pytest.mark.parametrize("contrast", [1.0, 1e-3])
def test_amg_equals_direct(packing, contrast: float) -> None:
    """AMG-preconditioned CG (the static route from 10,000 or 25,000 particles) gives the direct solve's C,
    also with a 1e-3 stiffness contrast between two halves of the packing (the soft-interface case,
    where the iteration count grows ~5x). Tolerance: CG to relative residual 1e-10 leaves an error
    quadratic in it in the condensed C; 1e-8 of the largest entry is loose."""
    nb = len(packing.pairs)
    soft = packing.position[packing.pairs[:, 0], 0] < 0.5 * packing.box[0]
    s_n = np.where(soft, contrast, 1.0) * SIGMA_N * np.ones(nb)
    args = (packing.position, packing.radius, packing.box, packing.pairs, s_n, 0.5 * s_n)
    c_amg = elastic_response(*args, solver="amg", columns=(0, 1, 2))
    c_lu = elastic_response(*args, solver="direct", columns=(0, 1, 2))
    assert np.allclose(c_amg[:3], c_lu[:3], rtol=0, atol=1e-8 * np.abs(c_lu[:3]).max())


def test_auto_solver_switches_to_amg_earlier_on_a_stiff_network() -> None:
    """`solver="auto"`: SuperLU below the size where AMG-CG is faster, which is smaller when every bond
    is within STIFF_CONTRAST of the stiffest (few AMG iterations) than at a soft-interface contrast."""
    stiff = np.array([1.0, 0.1]) * SIGMA_N  # E_i/E_t = 0.1: the nacre-like cells
    soft = np.array([1.0, 1e-3]) * SIGMA_N  # E_i/E_t = 1e-3: ~140 AMG iterations
    assert auto_solver(AMG_ABOVE_STIFF - 1, stiff) == "direct"
    assert auto_solver(AMG_ABOVE_STIFF, stiff) == "amg"
    assert auto_solver(AMG_ABOVE_STIFF, soft) == "direct"
    assert auto_solver(AMG_ABOVE - 1, soft) == "direct"
    assert auto_solver(AMG_ABOVE, soft) == "amg"


def test_rve_moduli_of_homogeneous_sample_are_plane_strain(network: BondNetwork) -> None:
    """Eqs 22-23 on a homogeneous packing give E/(1 − ν²) of the same direction."""
    ex, ey = rve_moduli(network.C)
    for mod, d in ((ex, "x"), (ey, "y")):
        E, nu = youngs_modulus_and_poisson(network.C, d)
        # The two differ only through the anisotropy of the finite packing (measured ≤ 0.6% at
        # n = 1000 for 3 seeds); 3% leaves room for other seeds.
        assert mod == pytest.approx(E / (1 - nu**2), rel=0.03)


def test_first_break_is_a_fraction_of_the_strength(network: BondNetwork) -> None:
    out = first_break_stress(network, strength=1.0e7)
    # The most loaded bond breaks first: the macroscopic stress is below the bond strength and
    # below the paper's peak Σ/σ_Rc = 1/2.12 = 0.47 (the peak comes later, after some damage).
    # Measured at n = 1000, seeds 1-20: (0.407 ± 0.029) σ_Rc (0.350-0.451; this packing, seed 2:
    # 0.428); the first break is an extreme over the bonds, so the window is mean ± 3 std.
    assert 0.32e7 < out["stress"] < 0.49e7


# ---------------------------------------------------------------------------------------------
# The explicit quasi-static engine
# ---------------------------------------------------------------------------------------------

def test_agrees_with_explicit_quasi_static_engine() -> None:
    pytest.importorskip("engine.loading")
    from engine.loading import LoadingRun
    from engine.packing import make_packing
    from engine.simulation import Simulation

    p = make_packing(500, seed=3)
    nb = len(p.pairs)
    alpha = 0.21
    net = BondNetwork(p.position, p.radius, p.box, p.pairs, SIGMA_N, alpha * SIGMA_N)
    for lateral in ("fixed", "free"):
        sim = Simulation(p.position, p.radius, p.box, p.pairs, np.full(nb, SIGMA_N),
                         np.full(nb, alpha * SIGMA_N), np.full(nb, np.inf))
        run = LoadingRun(sim, direction="x", lateral=lateral, max_strain=2e-4)
        run.advance(max_wall_s=120)
        assert run.finished
        cv = run.curve
        eps = cv["strain"][-1]
        e = np.zeros(6)
        e[0] = 1.0
        e[1:3] = cv["lateral_strain"][-1] / eps  # the explicit run's own lateral strains
        static = (net.C @ e) * eps
        # Issue 5: the two routes agree within 1% (measured 0.05% for Σ_xx at n = 500; the
        # explicit run is finite-strain and dynamic, 2e-4 strain keeps the nonlinearity ~1e-4).
        assert cv["stress"][-1][0] == pytest.approx(static[0], rel=0.01)
        if lateral == "fixed":
            assert cv["stress"][-1][1] == pytest.approx(static[1], rel=0.01)


def test_rve_moduli_from_the_network_equals_from_c(packing) -> None:
    # engine.runner calls rve_moduli with the network arguments and reads ["E_x"], ["E_y"].
    args = (packing.position, packing.radius, packing.box, packing.pairs, SIGMA_N, 0.21 * SIGMA_N)
    m = rve_moduli(*args)
    ex, ey = rve_moduli(elastic_response(*args, columns=(0, 1, 2)))
    # Same linear solves (CG tolerance 1e-10): identical to ~1e-9.
    assert m["E_x"] == pytest.approx(ex, rel=1e-8) and m["E_y"] == pytest.approx(ey, rel=1e-8)
    assert m.E_x == m[0]
