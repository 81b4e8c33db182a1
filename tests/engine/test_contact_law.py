"""The law of a broken bond in contact, each `contact` option (`engine.bond_law.ContactLaw`, Sec. 2.2).

Two-particle cases through the compiled one-bond law (the `law` helper of test_bond_law), and the
break energy of `_release` against the law's own stored energy. Tolerances: forces are products of a
few floating-point factors, so rtol 1e-12 is round-off; rotations of 1e-6 rad make the small-angle
error of the bending ~1e-6 relative (rtol 1e-4, as in test_bond_law).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_bond_law import RADII, SN, ST, R, law, rstar

from engine import integrate as K
from engine.bond_law import (
    MOMENT_CAPPED,
    MOMENT_NONE,
    NORMAL_RADII_SUM,
    ContactLaw,
    mindlin_ratio,
)
from engine.spec import SpecError, validate_spec


@pytest.mark.parametrize("r1,r2", RADII)
def test_moment_options(r1, r2):
    """'elastic' carries k_bend θ (Eq 6); 'none' carries no moment and forgets the bending; 'capped'
    holds |M_T| at μ|N|R* and dissipates the excess like slip."""
    rs, f, th, mu = rstar(r1, r2), r1 / (r1 + r2), 1e-3, 0.3
    L0 = r1 + r2
    d = 1e-4 * R
    bend = {"phi_i": (0, 0, -(1 - f) * th), "phi_j": (0, 0, f * th), "broken": 1, "mu": mu}
    kn, kb = 4 * SN * rs, 4 * SN * rs**3
    (_, _, e_el, fr_el), load, _, _ = law(r1, r2, (L0 - d, 0, 0), **bend)
    assert np.isclose(load[5], kb * th, rtol=1e-4) and fr_el == 0
    (_, _, e_none, fr_none), load, hist, _ = law(r1, r2, (L0 - d, 0, 0), moment=MOMENT_NONE, **bend)
    # what torque is left is the shear force's lever: the opposite rotations move the contact points by O(th² R),
    # measured 2e-8 of k_bend th at th = 1e-3
    assert np.all(np.abs(load[3:]) < 1e-6 * kb * th) and np.all(hist[6:9] == 0) and fr_none == 0
    assert np.isclose(e_el - e_none, 0.5 * kb * th * th, rtol=1e-4)  # the bending energy is gone
    (N, _, _, fr_cap), load, hist, _ = law(r1, r2, (L0 - d, 0, 0), moment=MOMENT_CAPPED, **bend)
    cap = mu * abs(N) * rs
    assert kb * th > 10 * cap  # the case is in the capped regime
    assert np.isclose(np.linalg.norm(load[3:6]), cap, rtol=1e-12)
    assert np.isclose(fr_cap, cap * (th - cap / kb), rtol=1e-4)  # μ|N|R* times the rolling slip
    # below the cap 'capped' is 'elastic'
    small = dict(bend, phi_i=(0, 0, -(1 - f) * 1e-9), phi_j=(0, 0, f * 1e-9))
    _, l_el, _, _ = law(r1, r2, (L0 - d, 0, 0), **small)
    _, l_cap, _, _ = law(r1, r2, (L0 - d, 0, 0), moment=MOMENT_CAPPED, **small)
    assert np.allclose(l_el, l_cap, rtol=1e-12, atol=0)
    assert kn > 0


@pytest.mark.parametrize("r1,r2", RADII)
def test_normal_reference(r1, r2):
    """A bond made at L0 = 1.05 (R1 + R2) and broken: from 'bond_length' it is in contact below L0,
    from 'radii_sum' only below R1 + R2, with the same stiffness k_n."""
    rs = rstar(r1, r2)
    kn = 4 * SN * rs
    L0 = 1.05 * (r1 + r2)
    between = 1.02 * (r1 + r2)
    (N, _, _, _), _, _, _ = law(r1, r2, (between, 0, 0), broken=1, L0=L0)
    assert np.isclose(N, kn * (between - L0), rtol=1e-12)
    (N, _, e, _), load, _, _ = law(r1, r2, (between, 0, 0), broken=1, L0=L0, normal_ref=NORMAL_RADII_SUM)
    assert N == 0 and e == 0 and np.all(load == 0)
    inside = 0.99 * (r1 + r2)
    (N, _, _, _), _, _, _ = law(r1, r2, (inside, 0, 0), broken=1, L0=L0, normal_ref=NORMAL_RADII_SUM)
    assert np.isclose(N, kn * (inside - (r1 + r2)), rtol=1e-9)
    # an intact bond ignores the option: Eq 3 from L0
    (N, _, _, _), _, _, _ = law(r1, r2, (between, 0, 0), broken=0, L0=L0, normal_ref=NORMAL_RADII_SUM)
    assert np.isclose(N, kn * (between - L0), rtol=1e-12)


def test_mindlin_tangential_stiffness():
    """'mindlin': k_t = 2(1 − ν)/(2 − ν) k_n per bond phase (a mixed bond the mean ν), and the sticking
    force of a broken bond uses it."""
    cl = ContactLaw(tangential="mindlin", poisson=(0.2, 0.3))
    assert np.allclose(cl.tangential_ratio_phase(), [1.6 / 1.8, 1.4 / 1.7, 1.5 / 1.75], rtol=1e-15)
    kn, kt = np.array([1.0, 2.0, 3.0]), np.array([0.3, 0.6, 0.9])
    assert np.allclose(cl.contact_stiffness(kn, kt, np.array([0, 1, 2])), cl.tangential_ratio_phase() * kn)
    assert np.array_equal(ContactLaw().contact_stiffness(kn, kt, np.array([0, 1, 2])), kt)
    rs = rstar(R, R)
    ktc = mindlin_ratio(0.2) * 4 * SN * rs
    L0, d, u = 2 * R, 1e-4 * R, 1e-7 * R  # sticking: k_t u far below μ|N|
    (_, T2, _, fr), _, _, _ = law(R, R, (L0 - d, u, 0), broken=1, kt_contact=ktc)
    assert fr == 0 and np.isclose(np.sqrt(T2), ktc * u, rtol=1e-3)
    (_, T2b, _, _), _, _, _ = law(R, R, (L0 - d, u, 0), broken=1)
    assert np.isclose(np.sqrt(T2 / T2b), ktc / (4 * ST * rs), rtol=1e-9)


@pytest.mark.parametrize("law_kw", [{}, {"moment": "none"}, {"moment": "capped"}, {"bending_history": "reset"},
                                    {"normal_reference": "radii_sum"}, {"tangential": "mindlin"}])
def test_break_energy_is_the_stored_energy_lost(law_kw):
    """`_release` of a bond broken in compression and shear and bent equals its intact energy minus the
    energy the broken law then stores (the next `beam_bond` call at the same position)."""
    cl = ContactLaw(**law_kw)
    moment, normal_ref, reset = cl.kernel_codes()
    rs, f = rstar(R, R), 0.5
    L0, d, mu = 2.04 * R, 6e-2 * R, 0.3  # bonded 2 % apart, compressed to 1 % inside R1 + R2: in contact
    th = 5e-2  # above the 'capped' limit μ|N|R*/k_bend = 0.036 rad
    kw = {"phi_i": (0, 0, -(1 - f) * th), "phi_j": (0, 0, f * th), "L0": L0, "mu": mu}
    ktc = cl.contact_stiffness(np.array([4 * SN * rs]), np.array([4 * ST * rs]), np.array([0]))[0]
    # the intact bond, compressed by d, sheared and bent: its history
    (_, _, e_intact, _), _, hist, params = law(R, R, (L0 - d, 3e-3 * R, 0), broken=0, kt_contact=ktc, **kw)
    hist = hist[None, :].copy()
    params = params[None, :].copy()
    released = K._release(0, params, hist, mu, moment, normal_ref, reset)
    # the broken law at the same place, no further motion: what it stores
    from engine.bond_law import beam_bond

    load, drot = np.zeros((1, 9)), np.zeros((2, 5))
    drot[:, 3] = 1.0
    N, _, e_broken, fr = beam_bond(0, L0 - d, 3e-3 * R, 0.0, drot, 0, 1, params, hist, load, 1, mu, moment,
                                   normal_ref)
    assert N < 0 and fr == 0.0  # in contact, and _release left nothing above the caps
    assert np.isclose(released, e_intact - e_broken, rtol=1e-6, atol=1e-9 * e_intact)


def test_spec_contact_fields_and_route():
    """The spec's `contact` defaults are the law of every route; the implicit route refuses another
    law naming the field, and `auto` then takes the explicit route."""
    s = validate_spec({"name": "c"})
    assert not s.contact.implicit_unsupported() and ContactLaw.from_spec(s.model_dump()) == ContactLaw()
    with pytest.raises(SpecError) as exc:
        validate_spec({"name": "c", "contact": {"moment": "sideways"}})
    assert "contact.moment = 'sideways'" in str(exc.value) and "'elastic', 'capped' or 'none'" in str(exc.value)
    with pytest.raises(SpecError) as exc:
        validate_spec({"name": "c", "solver": {"mode": "implicit"}, "contact": {"moment": "capped"}})
    assert "contact.moment = 'capped'" in str(exc.value) and "'elastic'" in str(exc.value)
    validate_spec({"name": "c", "solver": {"mode": "implicit"}, "contact": {"tangential": "mindlin"}})
    from engine.routes.base import _failure_route

    # `auto` loads to failure on the explicit route, which has every law
    soft = validate_spec({"name": "c", "interface": {"young_modulus": 4e8, "strength": 5e6}}).model_dump()
    soft["contact"]["moment"] = "none"
    assert _failure_route(soft, "x")[0] == "full"


def _small_alumina(contact: dict[str, str]) -> dict:
    """A 600-particle alumina-like cell (ρ = 6, φ = 0.75, the paper's E and Σ, Σ_i = 200 MPa) loaded
    axially to failure: a few seconds per run, and the interfaces crack and slide (regime 1)."""
    return {"name": "contact law", "contact": contact,
            "geometry": {"type": "brick_and_mortar", "aspect_ratio": 6, "overlap_ratio": 0.25,
                         "tablet_fraction": 0.75, "thickness_layers": 3},
            "tablet": {"young_modulus": 4e11, "poisson_ratio": 0.2, "strength": 5.3e9},
            "interface": {"young_modulus": 4e10, "poisson_ratio": 0.2, "strength": 2e8},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": 600, "seed": 1},
            "solver": {"mode": "full"}}


@pytest.mark.parametrize("contact", [{"moment": "none"}, {"moment": "capped"}, {"bending_history": "reset"},
                                     {"tangential": "mindlin"}])
def test_energy_balance_through_failure(contact):
    """Each contact law, run to the end through the spec: the energy balance (work = stored + kinetic +
    friction + damping + released) closes within 1 % of the work over the whole curve (the solver
    issue's bound; measured 0.12-0.28 % on this cell for these laws and the default), and the broken
    interfaces carry friction (friction_work > 0)."""
    import engine

    sm = engine.run(_small_alumina(contact)).summary
    assert sm["energy_balance_error"] < 1e-2, sm["energy_balance_error"]
    assert sm["directions"]["axial"]["friction_work"] > 0
    assert sm["route"] == "explicit"


def test_contact_law_survives_a_checkpoint():
    """Simulation.get_state / from_state carry the law (its kernel codes and the contacts' k_t rule)."""
    from dem_helpers import make_sim

    from engine.simulation import Simulation

    law = ContactLaw(moment="capped", bending_history="reset", tangential="mindlin", poisson=(0.2, 0.25))
    sim = make_sim((4, 4, 4), contact_law=law)
    back = Simulation.from_state(sim.get_state())
    assert back.contact_law == law
    assert np.array_equal(back.ctrl, sim.ctrl) and np.array_equal(back.bonds.params, sim.bonds.params)
