"""LoadingRun: tension to failure, the finishing rule, per-bond strain at break, per-particle broken
counts, the progress hook, lateral control and the energy balance.

Tolerances: lateral stress (free) below 1e-3 of the axial stress (feed-forward on the strain ratio
plus a proportional servo: the residual is the servo's lag, measured ~1e-5 on a random packing);
energy residual before failure below 1e-4 of the
work (the trapezoid work of each affine step is exact to O(d eps^2); velocity Verlet to O(dt^2)).
"""

from __future__ import annotations

import numpy as np
import pytest
from dem_helpers import make_sim

from engine.loading import LoadingRun


@pytest.fixture(scope="module")
def failed_run():
    sim = make_sim((10, 7, 7), strength=1e10)
    calls = []
    run = LoadingRun(sim, "x", "free", record_every=100, progress=calls.append, progress_every_s=0.0)
    run.advance(max_steps=200000)
    return run, calls


def test_runs_to_failure(failed_run):
    run, calls = failed_run
    assert run.finished and run.reason == "failure complete"
    cv = run.curve
    k = int(np.argmax(cv["stress"][:, 0]))
    assert cv["stress"][-1, 0] < 0.05 * cv["stress"][k, 0]
    assert np.isclose(run.peak_stress, cv["stress"][:, 0].max(), rtol=0.05)
    assert cv["stress"].shape == (len(cv["strain"]), 6)
    assert np.all(np.diff(cv["strain"]) >= 0)
    # the fracture bursts raised E~ above the tolerance: the loading was held meanwhile (Eq 8)
    from engine import integrate as K

    assert run.sim.ictrl[K.I_HELD] > 0
    assert cv["ke_normalized"].max() > 1e-7


def test_broken_bookkeeping(failed_run):
    run, _ = failed_run
    sim = run.sim
    bas = run.broken_at_strain
    br = sim.bonds.broken != 0
    assert br.sum() > 0
    assert np.all(np.isnan(bas[~br]))
    assert np.all((bas[br] > 0) & (bas[br] <= sim.eps[0]))
    assert run.particle_broken_bonds().sum() == 2 * br.sum()
    cv = run.curve
    assert cv["broken_tablet"][-1] == br.sum()  # homogeneous sample: every bond is phase 0


def test_progress_hook(failed_run):
    _, calls = failed_run
    assert len(calls) > 2
    assert {"strain", "stress", "broken", "fraction", "step"} <= set(calls[0])
    assert calls[-1]["fraction"] == 1.0 and calls[-1]["finished"]
    f = [c["fraction"] for c in calls]
    assert all(0 <= x <= 1 for x in f)


def test_lateral_free_and_energy_balance(failed_run):
    run, _ = failed_run
    cv = run.curve
    pre = cv["broken_tablet"] == 0
    pre[:3] = False  # the servo starts from rest
    s = cv["stress"][pre]
    assert np.all(np.abs(s[:, 1:3]).max(axis=1) < 1e-3 * s[:, 0])
    assert np.all(cv["lateral_strain"][pre] < 0)  # Poisson contraction
    res = np.abs(cv["energy_residual"][pre]) / cv["work_cell"][pre]
    assert res.max() < 1e-4


def test_lateral_fixed_direction_y():
    sim = make_sim((5, 6, 5), strength=np.inf)
    run = LoadingRun(sim, "y", "fixed", max_strain=2e-4, strain_step_max=1e-5)
    assert run.advance(max_steps=100000)
    assert run.reason == "max_strain"
    assert sim.eps[1] == 2e-4 and sim.eps[0] == 0 and sim.eps[2] == 0
    s = sim.stress_voigt()
    assert s[1] > 0 and s[0] > 0  # tension and its lateral (Poisson) reaction in a fixed cell


def test_contacts_only_after_breakage():
    """The contact search is skipped while no bond has broken (and no unbonded pair touches);
    the first break switches it on."""
    from engine import integrate as K

    sim = make_sim((6, 5, 5), strength=1e10)
    run = LoadingRun(sim, "x", "fixed", max_strain=1e-3, strain_step_max=1e-5)
    run.advance(max_steps=50)
    assert sim.broken_count == 0 and sim.ictrl[K.I_CONTACTS] == 0 and len(sim.contacts.pairs) == 0
    run = LoadingRun(sim, "x", "fixed", record_every=50)
    run.advance(max_steps=100000)
    assert sim.broken_count > 0 and sim.ictrl[K.I_CONTACTS] == 1


def test_pure_shear_matches_the_static_solve():
    """lateral = "shear" (Sec. 2.5's pure shear, rotated into the cell): Σ = diag(τ, −τ, 0) and the
    explicit shear modulus τ/(ε_xx − ε_yy) equals the static solve's.

    Tolerances: the servo's lateral stress residual is ~1e-5 of τ (as for "free"), bounded at 1e-3;
    the explicit slope sits above the static one by the quasi-static lag at the default Ẽ
    tolerance (measured 2.5e-5 here with strain steps ≤ 1e-6; ≤ 0.6% on RVEs, docs/validation.md (b)),
    bounded at 2e-3.
    """
    from engine.calibration import PACKING
    from engine.packing import make_packing
    from engine.simulation import Simulation
    from engine.static_solve import BondNetwork, pure_shear_modulus

    pk = make_packing(800, seed=5, box_aspect=tuple(PACKING["box_aspect"]), kappa=PACKING["kappa"])
    nb = len(pk.pairs)
    sn, st = 1.0e10, 0.21e10
    sim = Simulation(pk.position, pk.radius, pk.box, pk.pairs, np.full(nb, sn), np.full(nb, st), np.full(nb, np.inf))
    run = LoadingRun(sim, "x", "shear", max_strain=2e-4, strain_step_max=1e-6, record_every=50)
    assert run.advance(max_steps=400000) and run.reason == "max_strain"
    cv = run.curve
    s = cv["stress"][5:]  # the servo starts from rest (first points: residual ~1e-3)
    assert np.all(np.abs(s[:, 1] + s[:, 0]) < 1e-3 * s[:, 0])  # Σ_yy = −Σ_xx
    assert np.all(np.abs(s[:, 2]) < 1e-3 * s[:, 0])  # Σ_zz = 0
    gamma = cv["strain"][-1] - cv["lateral_strain"][-1, 0]  # ε_xx − ε_yy
    g_explicit = cv["stress"][-1, 0] / gamma
    net = BondNetwork(pk.position, pk.radius, pk.box, pk.pairs, sn, st, columns=(0, 1, 2))
    g_static = pure_shear_modulus(net.C, "x")
    assert g_explicit == pytest.approx(g_static, rel=2e-3)
    # isotropic packing: G ≈ E/(2(1 + ν)) to the packing's anisotropy (a few % at 800 particles)
    from engine.static_solve import youngs_modulus_and_poisson

    E, nu = youngs_modulus_and_poisson(net.C, "x")
    assert g_static == pytest.approx(E / (2 * (1 + nu)), rel=0.08)


def _half_cut_sim(arrest_box):
    """A lattice whose only breakable bonds cross the plane x = L/2 in the lower half (y < H/2):
    once they break, the upper half still carries the load, the stress recovers with no break."""
    from dem_helpers import SIGMA_N, SIGMA_T, lattice_packing

    from engine.cell import min_image_np
    from engine.simulation import Simulation

    x, r, box, pairs = lattice_packing((8, 6, 4), seed=3)
    d = min_image_np(x[pairs[:, 1]] - x[pairs[:, 0]], box)
    xm = x[pairs[:, 0], 0] + 0.5 * d[:, 0]
    ym = (x[pairs[:, 0], 1] + 0.5 * d[:, 1]) % box[1]
    crosses = (np.abs(xm - box[0] / 2) < 0.5e-6) & (np.abs(d[:, 0]) > 1.0e-6) & (ym < box[1] / 2)
    strength = np.where(crosses, 3e9, np.inf)
    nb = len(pairs)
    sim = Simulation(x, r, box, pairs, np.full(nb, SIGMA_N), np.full(nb, SIGMA_T), strength)
    arrest_box["weak"] = int(crosses.sum())
    return sim


def test_crack_arrest_ends_a_run_with_a_residual_load_path():
    """After the peak, no bond broke while the strain grew by arrest_strain_fraction x the peak
    strain: the run ends ("crack arrested"), the broken count has capped at the weak bonds, and the
    stress is still far above the 5 % "failure complete" threshold (the intact half carries it).
    With the rule off the same run goes on to max_strain."""
    info = {}
    sim = _half_cut_sim(info)
    assert info["weak"] > 5
    run = LoadingRun(sim, "x", "fixed", record_every=20, arrest_strain_fraction=0.2)
    assert run.advance(max_steps=200000)
    assert run.reason == "crack arrested"
    cv = run.curve
    from engine import integrate as K

    peak_strain = sim.ctrl[K.C_PEAK_STRAIN]
    total = cv["broken_tablet"]
    assert 0 < total[-1] <= info["weak"]
    last_break = cv["strain"][int(np.argmax(total == total[-1]))]
    assert cv["strain"][-1] - last_break > 0.2 * peak_strain
    assert cv["stress"][-1, 0] > 0.2 * run.peak_stress  # a residual load path, not "failure complete"
    # resume through get_state/from_state keeps the arrest bookkeeping
    state = run.get_state()
    again = LoadingRun.from_state(state)
    assert again.arrest_strain_fraction == 0.2 and again._last_broken == total[-1]
    off = LoadingRun(_half_cut_sim({}), "x", "fixed", record_every=20, arrest_strain_fraction=None,
                     max_strain=float(cv["strain"][-1]) * 1.5)
    assert off.advance(max_steps=400000)
    assert off.reason == "max_strain"


def test_a_hold_cuts_the_strain_increment_once():
    """Eq 8 controller: while E~ exceeds the tolerance the loading is held, and the increment per
    step is cut by RATE_DECREASE once, on entering the hold, however long the hold lasts; loading
    resumes at that increment (before the fix it was cut on every held step and fell to
    STRAIN_STEP_MIN). Exact comparisons: the kernel multiplies by the same float constants."""
    from engine import config
    from engine import integrate as K

    sim = make_sim((6, 6, 6), strength=np.inf)
    run = LoadingRun(sim, "x", "fixed", record_every=1, ke_tolerance=1e-7, strain_step_initial=1e-7)
    run.advance(max_steps=20)  # loading, E~ small
    assert sim.obs[K.O_DEPS0] > 0  # the last step loaded
    # a burst: random velocities far above the tolerance; the next step still loads (Eq 8 reads the
    # previous step's E~), the ones after it are held
    rng = np.random.default_rng(3)
    sim.set_velocities(velocity=rng.normal(0.0, 1.0, sim.particles.velocity.shape))
    run.advance(max_steps=1)
    assert sim.obs[K.O_DEPS0] > 0 and sim.normalized_kinetic_energy > 1e-7
    rate_before, eps0, held0 = float(sim.ctrl[K.C_RATE]), float(sim.eps[0]), int(sim.ictrl[K.I_HELD])
    run.advance(max_steps=5)
    assert sim.ictrl[K.I_HELD] - held0 == 5  # held for all 5 steps
    assert float(sim.eps[0]) == eps0  # no strain imposed while held
    cut = max(rate_before * config.RATE_DECREASE, config.STRAIN_STEP_MIN)
    assert float(sim.ctrl[K.C_RATE]) == cut  # one cut for the whole hold
    # the burst decays under damping; loading resumes at the cut increment
    for _ in range(20000):
        run.advance(max_steps=1)
        if float(sim.eps[0]) > eps0:
            break
    assert float(sim.eps[0]) > eps0
    assert float(sim.obs[K.O_DEPS0]) == cut
