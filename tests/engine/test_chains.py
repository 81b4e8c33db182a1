"""Chains of bonded spheres against closed forms: axial, torsional and bending (cantilever)
compliance, and the buckling load of a clamped-free chain.

Chain: n bonds of rest length L0 = 2R along x, particle 0 clamped, loads at the tip, damped
dynamics to equilibrium. Small loads (rotations ~1e-4) keep geometric nonlinearity at ~1e-8.
Tolerances: 1e-4 relative for the exact discrete closed forms (the residual of the damped approach
to equilibrium, checked against a residual force below 1e-7 of the load); 2 % for buckling (the
Southwell estimate at 0.9 P_cr is biased by +0.3 % by the higher modes; discreteness -0.05 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.simulation import Simulation

R = 1e-6
SN, ST = 1e12, 2e11
NB = 12


def chain(nb=NB):
    L0 = 2 * R
    x = np.zeros((nb + 1, 3)) + 5e-6
    x[:, 0] += np.arange(nb + 1) * L0
    box = [x[-1, 0] + 10e-6, 10e-6 + 5e-6, 10e-6 + 5e-6]
    fixed = np.zeros(nb + 1, bool)
    fixed[0] = True
    pairs = np.stack([np.arange(nb), np.arange(1, nb + 1)], axis=1)
    sim = Simulation(x, np.full(nb + 1, R), box, pairs, np.full(nb, SN), np.full(nb, ST), np.full(nb, np.inf),
                     fixed=fixed, damping=0.7, contacts=False)
    rs = R / 2
    return sim, L0, dict(kn=4 * SN * rs, kt=4 * ST * rs, ktw=8 * ST * rs**3, kb=4 * SN * rs**3)


def relax(sim, load_scale, max_steps=400000, chunk=2000, rtol=1e-6):
    """Damped steps until the residual force (damping excluded) is below rtol * load_scale per
    component (load_scale: a number or (3,) per component) [N]."""
    p = sim.particles
    scale = np.broadcast_to(np.asarray(load_scale, dtype=float), (3,))
    res = np.inf
    for _ in range(max_steps // chunk):
        sim.step(chunk)
        res = (np.abs(p.force - p.damp_force)[p.fixed == 0].max(axis=0) / scale).max()
        if res < rtol:
            return
    raise AssertionError(f"no equilibrium: residual {res:.2e} of the load")


def test_axial_compliance():
    sim, L0, k = chain()
    P = 1e-4 * k["kn"] * R
    f = np.zeros((NB + 1, 3))
    f[-1, 0] = P
    sim.set_external(force=f)
    x0 = sim.particles.position[-1, 0]
    relax(sim, P)
    assert np.isclose(sim.particles.position[-1, 0] - x0, NB * P / k["kn"], rtol=1e-4)


def test_torsional_compliance():
    sim, L0, k = chain()
    M = 1e-4 * k["ktw"]
    t = np.zeros((NB + 1, 3))
    t[-1, 0] = M
    sim.set_external(torque=t)
    relax(sim, M / R)
    assert np.isclose(sim.particles.rotation[-1, 0], NB * M / k["ktw"], rtol=1e-4)


def cantilever_closed_form(P, nb, L0, kt, kb):
    """Tip deflection of the discrete chain under a tip force P (exact for the beam law, small
    rotations): bond m carries shear P and moment P (nb - m + 1/2) L0 at its contact point;
    u_j = u_i + a (theta_i + theta_j) + P/k_t, theta_j = theta_i + M/k_b, a = L0/2."""
    u = th = 0.0
    a = L0 / 2
    for m in range(1, nb + 1):
        M = P * (nb - m + 0.5) * L0
        th_new = th + M / kb
        u = u + a * (th + th_new) + P / kt
        th = th_new
    return u, th


def test_cantilever_tip_deflection():
    sim, L0, k = chain()
    P = 1e-6 * k["kb"] / (NB * L0) / R * R  # tip rotation ~ 1e-6 * NB/2: small
    f = np.zeros((NB + 1, 3))
    f[-1, 1] = P
    sim.set_external(force=f)
    y0 = sim.particles.position[-1, 1]
    relax(sim, P)
    u, th = cantilever_closed_form(P, NB, L0, k["kt"], k["kb"])
    assert np.isclose(sim.particles.position[-1, 1] - y0, u, rtol=1e-4)
    assert np.isclose(sim.particles.rotation[-1, 2], th, rtol=1e-4)
    # and the continuum Timoshenko cantilever (EI = k_b L0, GA = k_t L0): discreteness ~ 1/nb^2
    L = NB * L0
    timo = P * L**3 / (3 * k["kb"] * L0) + P * L / (k["kt"] * L0)
    assert np.isclose(u, timo, rtol=0.01)


@pytest.mark.parametrize("nb", [10])
def test_buckling_clamped_free(nb):
    """Southwell: lateral tip deflection under a small lateral load Q amplifies as 1/(1 - P/P_cr);
    P_cr = P / (1 - d0/d) from the deflections without (d0) and with the axial load P (d)."""
    sim0, L0, k = chain(nb)
    L = nb * L0
    EI, GA = k["kb"] * L0, k["kt"] * L0
    Pe = np.pi**2 * EI / (4 * L**2)
    p_cr = Pe / (1 + Pe / GA)  # Euler with the shear correction (Engesser)
    Q = 1e-7 * Pe
    deflections = []
    for Pax in (0.0, 0.9 * p_cr):
        sim, _, _ = chain(nb)
        f = np.zeros((nb + 1, 3))
        f[-1, 0] = -Pax
        f[-1, 1] = Q
        sim.set_external(force=f)
        y0 = sim.particles.position[-1, 1]
        relax(sim, [max(Pax, Q), Q, Q], max_steps=1500000, chunk=5000, rtol=1e-5)
        deflections.append(sim.particles.position[-1, 1] - y0)
    d0, d = deflections
    est = 0.9 * p_cr / (1 - d0 / d)
    assert abs(est / p_cr - 1) < 0.02
