"""Two-particle cases of the beam law (Eqs 1-7) for equal and unequal radii.

Tolerances. Stiffness checks use displacements of 1e-6 of the radius, so second-order geometric
terms are 1e-6 relative: rtol 1e-5. The Rankine threshold is probed at (1 -+ 1e-9) of the exact
critical displacement: round-off in delta_N = |l| - L0 (relative error about 1e-16 * L0/delta,
with delta/L0 ~ 1e-3) is far below 1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from engine import integrate as K
from engine.bond_law import beam_bond, phase_table_parameters, rankine_stress, rotation_coefficients, series
from engine.simulation import Simulation

R = 1e-6
SN, ST, SR = 1e12, 2e11, 5e9
RADII = [(R, R), (R, 0.6 * R)]
C = np.array([10e-6, 10e-6, 10e-6])


def rstar(r1, r2):
    return r1 * r2 / (r1 + r2)


def pair(r1, r2, gap=1.0, sn=SN, st=ST, sr=SR, fixed=True, **kw):
    L0 = gap * (r1 + r2)
    x = np.array([C, C + [L0, 0, 0]])
    return Simulation(x, [r1, r2], [40e-6] * 3, [[0, 1]], [sn], [st], [sr],
                      fixed=[fixed, fixed], damping=0.0, **kw), L0


def law(r1, r2, l_new, phi_i=(0, 0, 0), phi_j=(0, 0, 0), broken=0, L0=None, mu=0.5, hist=None, moment=0,
        normal_ref=0, kt_contact=None):
    """Call the compiled one-bond law directly from a stress-free bond along x (moment, normal_ref:
    the `ContactLaw` codes; kt_contact: the broken law's k_t, default the intact one)."""
    L0 = (r1 + r2) if L0 is None else L0
    rs = rstar(r1, r2)
    ktc = 4 * ST * rs if kt_contact is None else kt_contact
    params = np.array([[r1 / (r1 + r2), L0, rs, 4 * SN * rs, 4 * ST * rs, 8 * ST * rs**3, 4 * SN * rs**3, 1.0, ktc]])
    history = np.zeros((1, 11)) if hist is None else hist
    if hist is None:
        history[0, 0] = 1.0
        history[0, 10] = L0
    load = np.zeros((1, 9))
    drot = np.zeros((2, 5))
    for k, phi in enumerate((phi_i, phi_j)):
        drot[k, :3] = phi
        drot[k, 3:] = rotation_coefficients(*phi)
    out = beam_bond(0, *l_new, drot, 0, 1, params, history, load, broken, mu, moment, normal_ref)
    return out, load[0], history[0], params[0]


@pytest.mark.parametrize("r1,r2", RADII)
def test_four_stiffnesses(r1, r2):
    rs = rstar(r1, r2)
    L0 = r1 + r2
    d = 1e-6 * R
    # Eq 3: normal
    (N, _, _, _), load, _, _ = law(r1, r2, (L0 + d, 0, 0))
    assert np.isclose(N / d, 4 * SN * rs, rtol=1e-9)
    assert np.allclose(load[:3], [4 * SN * rs * d, 0, 0], rtol=1e-9, atol=0)
    # Eq 4: tangential (j moved along y): force on i along +y, k_t = 4 sigma_T R*
    (_, T2, _, _), load, _, _ = law(r1, r2, (L0, d, 0))
    assert np.isclose(np.sqrt(T2) / d, 4 * ST * rs, rtol=1e-5)
    # Eq 5: twist (j rotated about the bond axis)
    th = 1e-6
    _, load, _, _ = law(r1, r2, (L0, 0, 0), phi_j=(th, 0, 0))
    assert np.isclose(load[3] / th, 8 * ST * rs**3, rtol=1e-9)
    assert np.isclose(-load[6] / th, 8 * ST * rs**3, rtol=1e-9)
    # Eq 6: bending about z, applied so that the contact points do not move: phi_i = -(1-f) th,
    # phi_j = f th (relative rotation th), so no shear enters.
    f = r1 / (r1 + r2)
    (_, T2, _, _), load, _, _ = law(r1, r2, (L0, 0, 0), phi_i=(0, 0, -(1 - f) * th), phi_j=(0, 0, f * th))
    assert np.isclose(load[5] / th, 4 * SN * rs**3, rtol=1e-5)
    assert np.isclose(-load[8] / th, 4 * SN * rs**3, rtol=1e-5)
    assert np.sqrt(T2) < 1e-5 * 4 * ST * rs * th * R


@pytest.mark.parametrize("r1,r2", RADII)
def test_stiffness_in_simulation(r1, r2):
    """The same stiffness seen through the whole step (positions moved, one step)."""
    sim, L0 = pair(r1, r2, gap=1.05)
    d = 1e-6 * R
    sim.particles.position[1, 0] += d
    sim.step(1)
    rs = rstar(r1, r2)
    assert np.isclose(sim.bonds.force[0, 0], 4 * SN * rs * d, rtol=1e-6)
    assert np.isclose(sim.particles.force[0, 0], 4 * SN * rs * d, rtol=1e-6)
    assert np.isclose(sim.particles.force[1, 0], -4 * SN * rs * d, rtol=1e-6)
    # Love stress of one bond: Sigma_xx = N L / V
    assert np.isclose(sim.stress()[0, 0], 4 * SN * rs * d * (L0 + d) / 40e-6**3, rtol=1e-6)


def _breaks_at(r1, r2, direction, amplitude):
    sim, L0 = pair(r1, r2)
    sim.particles.position[1] += amplitude * np.asarray(direction, dtype=float)
    sim.step(1)
    return bool(sim.bonds.broken[0]), sim


def _critical(r1, r2, direction):
    """Amplitude at which Eq 7 reaches sigma_Rc for j moved along `direction` in one step."""
    rs = rstar(r1, r2)
    L0 = r1 + r2
    dvec = np.asarray(direction, float)

    def excess(a):
        l = np.array([L0, 0, 0]) + a * dvec
        dist = np.linalg.norm(l)
        n = l / dist
        du = a * dvec - np.dot(a * dvec, n) * n
        N = 4 * SN * rs * (dist - L0)
        T = 4 * ST * rs * np.linalg.norm(du)
        return rankine_stress(N, T, rs) - SR

    return brentq(excess, 1e-12 * R, 0.5 * R, xtol=1e-30, rtol=1e-15)


@pytest.mark.parametrize("r1,r2", RADII)
@pytest.mark.parametrize("direction", [(1, 0, 0), (0, 1, 0), (1, 1, 0)], ids=["tension", "shear", "combined"])
def test_rankine_break_exact(r1, r2, direction):
    a = _critical(r1, r2, direction)
    if direction == (1, 0, 0):  # pure tension: N = sigma_Rc 4 pi R*^2 exactly
        rs = rstar(r1, r2)
        assert np.isclose(a, SR * 4 * np.pi * rs**2 / (4 * SN * rs), rtol=1e-12)
    below, _ = _breaks_at(r1, r2, direction, a * (1 - 1e-9))
    above, sim = _breaks_at(r1, r2, direction, a * (1 + 1e-9))
    assert not below
    assert above
    assert sim.bonds.broken_at_strain[0] == 0.0  # no imposed strain in a free run


@pytest.mark.parametrize("r1,r2", RADII)
def test_no_break_in_compression(r1, r2):
    a = _critical(r1, r2, (1, 0, 0))
    broken, sim = _breaks_at(r1, r2, (-1, 0, 0), 20 * a)
    assert not broken
    assert sim.bonds.force[0, 0] < 0  # the compressed bond pushes i away from j


@pytest.mark.parametrize("r1,r2", RADII)
@pytest.mark.parametrize("axis", [0, 2], ids=["twist", "bending"])
def test_no_break_under_pure_moment(r1, r2, axis):
    """Equal and opposite torques 100x larger than any force-equivalent of the strength: Eq 7 sees
    no normal or shear stress, the bond holds. Equilibrium checked: M = k theta."""
    sim, _ = pair(r1, r2, fixed=False, dt=None)
    sim.ctrl[K.C_DAMP] = 0.7  # damped to reach equilibrium
    rs = rstar(r1, r2)
    k = 8 * ST * rs**3 if axis == 0 else 4 * SN * rs**3
    M = 1e-3 * k  # theta = 1e-3 rad: well inside small rotations
    assert M > 0
    tq = np.zeros((2, 3))
    tq[0, axis] = -M
    tq[1, axis] = M
    sim.set_external(torque=tq)
    sim.step(20000)
    assert sim.bonds.broken[0] == 0
    th = sim.particles.rotation[1, axis] - sim.particles.rotation[0, axis]
    assert np.isclose(th, 1e-3, rtol=2e-3)  # 2e-3: geometric terms of order theta


def test_mixed_bond_parameters():
    """The production phase table (engine.runner.per_bond_parameters calls it): Eq 2 for mixed bonds."""
    bp = np.array([2, 2, 0, 1])
    sn, st, sr = phase_table_parameters(bp, (4e11, 8e10, 5e9), (4e10, 8e9, 5e8))
    assert sn[3] == 4e10 and st[3] == 8e9 and sr[3] == 5e8
    assert np.isclose(sn[0], 2 * 4e11 * 4e10 / 4.4e11) and sn[2] == 4e11
    assert np.isclose(st[0], series(8e10, 8e9))
    assert sr[0] == 5e8 and sr[2] == 5e9
    # the mixed bond's stiffness in a simulation is 4 sigma* R*
    sim, _ = pair(R, R, sn=sn[0], st=st[0], sr=sr[0])
    d = 1e-6 * R
    sim.particles.position[1, 0] += d
    sim.step(1)
    assert np.isclose(sim.bonds.force[0, 0], 4 * sn[0] * R / 2 * d, rtol=1e-6)


@pytest.mark.parametrize("r1,r2", RADII)
def test_broken_bond(r1, r2):
    rs = rstar(r1, r2)
    L0 = r1 + r2
    kn, kt = 4 * SN * rs, 4 * ST * rs
    d = 1e-4 * R
    # no tension
    (N, _, e, _), load, _, _ = law(r1, r2, (L0 + d, 0, 0), broken=1)
    assert N == 0 and np.all(load == 0) and e == 0
    # same compressive stiffness
    (N, _, _, _), load, _, _ = law(r1, r2, (L0 - d, 0, 0), broken=1)
    assert np.isclose(N, -kn * d, rtol=1e-12)
    # Coulomb cap: shear much larger than mu |N| / k_t
    mu = 0.3
    (N, T2, _, fric), load, hist, _ = law(r1, r2, (L0 - d, 10 * d, 0), broken=1, mu=mu)
    assert np.isclose(np.sqrt(T2), mu * abs(N), rtol=1e-12)
    assert fric > 0
    # below the cap: elastic sticking with k_t
    (N, T2, _, fric), _, _, _ = law(r1, r2, (L0 - d, 1e-3 * d, 0), broken=1, mu=mu)
    assert np.isclose(np.sqrt(T2), kt * 1e-3 * d * L0 / np.hypot(L0 - d, 1e-3 * d) * (L0 - d) / L0, rtol=1e-3)
    assert fric == 0
    # only M_T: twist carries nothing, bending carries k_bend theta
    th = 1e-6
    _, load, _, _ = law(r1, r2, (L0 - d, 0, 0), phi_j=(th, 0, 0), broken=1)
    assert load[3] == 0 and load[6] == 0
    f = r1 / (r1 + r2)
    _, load, _, _ = law(r1, r2, (L0 - d, 0, 0), phi_i=(0, 0, -(1 - f) * th), phi_j=(0, 0, f * th), broken=1)
    assert np.isclose(load[5] / th, 4 * SN * rs**3, rtol=1e-4)


def test_broken_bond_in_simulation_has_no_tension():
    """Break a bond in tension, then pull further: no force; push back: compressive force."""
    a = _critical(R, R, (1, 0, 0))
    broken, sim = _breaks_at(R, R, (1, 0, 0), 1.5 * a)
    assert broken
    sim.step(1)
    assert np.all(sim.bonds.force[0] == 0)
    sim.particles.position[1, 0] -= 3 * a
    sim.step(1)
    assert np.isclose(sim.bonds.force[0, 0], -4 * SN * (R / 2) * 1.5 * a, rtol=1e-6)


def test_new_contact_between_unbonded_particles():
    """A never-bonded pair that overlaps by delta gets the compressive force k_n delta of a bond
    between their phases (Eq 3 with Eq 2), and no tension when apart."""
    d = 1e-3 * R
    x = np.array([C, C + [2 * R, 0, 0], C + [4 * R - d, 0, 0]])
    sim = Simulation(x, [R, R, R], [40e-6] * 3, [[0, 1]], [SN], [ST], [SR], fixed=[1, 1, 1], damping=0.0)
    assert sim.ictrl[K.I_CONTACTS] == 1  # contacts on from the start: an unbonded pair touches
    sim.step(1)
    kn = 4 * SN * R / 2
    assert np.isclose(sim.particles.force[2, 0], kn * d, rtol=1e-9)
    assert np.isclose(sim.particles.force[1, 0], -kn * d, rtol=1e-9)
    sim.particles.position[2, 0] += 2 * d
    sim.step(1)
    assert sim.particles.force[2, 0] == 0.0


@pytest.mark.parametrize("r1,r2", RADII)
def test_assembled_stiffness_matches_the_kernel_forces(r1, r2):
    """One bond law: the 12x12 stiffness the static and sequential-linear routes assemble
    (`engine.static_solve.bond_stiffness_matrix`) is the derivative of the explicit kernel's forces
    and moments (`beam_bond`, with the parameters `Simulation` gives it), checked by finite
    differences on a bonded pair with a gap, at an oblique direction, for random small motions of
    both particles. Displacements of 1e-7 of the radius (rotations 1e-7 rad): the kernel's
    finite-rotation and geometric terms are then ~1e-7 of the linear ones, so rtol 1e-5."""
    from engine.static_solve import bond_stiffness_matrix

    n = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    L0 = 1.04 * (r1 + r2)
    x = np.array([C, C + L0 * n])
    sim = Simulation(x, [r1, r2], [40e-6] * 3, [[0, 1]], [SN], [ST], [SR], damping=0.0)
    K12 = bond_stiffness_matrix(x[0], x[1], r1, r2, SN, ST, lever="scaled")
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.standard_normal(12)
        q[[0, 1, 2, 6, 7, 8]] *= 1e-7 * R
        q[[3, 4, 5, 9, 10, 11]] *= 1e-7
        history = sim.bonds.history.copy()
        load = np.zeros((1, 9))
        drot = np.zeros((2, 5))
        for k, phi in enumerate((q[3:6], q[9:12])):
            drot[k, :3] = phi
            drot[k, 3:] = rotation_coefficients(*phi)
        l_new = L0 * n + q[6:9] - q[0:3]
        beam_bond(0, *l_new, drot, 0, 1, sim.bonds.params, history, load, 0, 0.5)
        kernel = np.concatenate([load[0, 0:3], load[0, 3:6], -load[0, 0:3], load[0, 6:9]])
        assembled = -K12 @ q
        for blk in range(4):  # force on i, moment on i, force on j, moment on j (each in its own unit)
            a, b = kernel[3 * blk:3 * blk + 3], assembled[3 * blk:3 * blk + 3]
            assert np.allclose(a, b, rtol=0, atol=1e-5 * np.abs(b).max()), (blk, a, b)
