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


# ---- lateral boundary: plane strain with a free in-plane lateral stress (issue 20) -----------------
def _rve_sim(strength: bool = True):
    """A 2,000-particle RVE (ρ = 6, ρ0 = 2.5, φ = 0.75, 3 layers, E_i/E_t = 0.1) whose interfaces crack
    from ε ≈ 1e-4 (peak ≈ 2.3e-4 along x); strength=False: unbreakable bonds (elastic)."""
    from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
    from engine.simulation import Simulation
    from engine.spec import validate_spec

    spec = {"name": "lateral", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 6.0,
                                            "overlap_ratio": 2.5 / 6.0, "tablet_fraction": 0.75,
                                            "thickness_layers": 3},
            "tablet": {"young_modulus": 1e11, "poisson_ratio": 0.2, "strength": 2e7},
            "interface": {"young_modulus": 1e10, "poisson_ratio": 0.2, "strength": 2e7 / 6},
            "discretization": {"particles": 2000, "seed": 1}}
    sd = validate_spec(spec).model_dump(mode="json")
    sc = build_scene(sd)
    sn, st, sr = per_bond_parameters(sc.bond_phase, phase_bond_parameters(sd))
    if not strength:
        sr = np.full(len(sr), np.inf)
    return Simulation(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, sc.particle_phase)


@pytest.mark.parametrize("direction", ["x", "y"])
def test_free_plane_is_plane_strain_with_free_in_plane_lateral_stress(direction):
    """lateral = "free_plane": ε_zz = 0 exactly and the in-plane lateral stress (Σ_yy under x, Σ_xx
    under y loading) stays ~0 along the whole curve, through the peak and the interface cracking.

    Tolerances: ε_zz is never incremented, so it is exactly 0 (no round-off either); the lateral
    stress after the first 5 % of the strain (the servo starts from rest) ≤ 1 % of the axial stress
    at every point (the issue's bound; measured 0.56 % (x) and 0.23 % (y) with the free_plane gain,
    ~1e-3 up to the peak); Σ_zz is the plane-strain reaction, ≈ ν Σ_axial (measured 0.20), > 0.1.
    """
    sim = _rve_sim()
    run = LoadingRun(sim, direction, "free_plane", max_strain=4e-4, record_every=50)
    assert run.advance(max_steps=100000) and run.reason == "max_strain"
    col, lat = (0, 1) if direction == "x" else (1, 0)
    cv = run.curve
    assert sim.broken_count > 100 and int(np.argmax(cv["stress"][:, col])) < 0.8 * len(cv["strain"])  # past the peak
    assert np.all(cv["lateral_strain"][:, 1] == 0.0) and sim.eps[2] == 0.0  # z: the last of the other axes
    after = cv["strain"] >= 0.05 * cv["strain"][-1]
    s = cv["stress"][after]
    assert np.all(np.abs(s[:, lat]) <= 1e-2 * s[:, col])
    assert np.all(s[:, 2] > 0.1 * s[:, col])  # z is held, not free
    assert cv["lateral_strain"][-1, 0] != 0.0  # the in-plane lateral axis moved


def test_free_3d_frees_both_lateral_stresses_and_free_is_its_alias():
    """lateral = "free_3d" (today's "free", kept bit for bit) servos both other axes: Σ_yy, Σ_zz ~0 and
    ε_zz contracts; "free" gives exactly the same trajectory.

    Tolerances: second half of an elastic curve, |Σ_yy|, |Σ_zz| ≤ 1 % of Σ_xx (the servo keeps its
    original gain 0.05, lag ~1/gain; measured 0.12 % and 0.48 %); ε_zz < −0.05 ε_xx (Poisson
    contraction, measured −0.108 ε_xx); the alias: exact equality (the same kernel code).
    """
    sim = _rve_sim(strength=False)
    run = LoadingRun(sim, "x", "free_3d", max_strain=1.5e-4, record_every=50)
    assert run.advance(max_steps=100000)
    cv = run.curve
    half = cv["strain"] >= 0.5 * cv["strain"][-1]
    s = cv["stress"][half]
    assert np.all(np.abs(s[:, 1:3]) <= 1e-2 * s[:, :1])
    assert sim.eps[2] < -0.05 * sim.eps[0] and np.all(cv["lateral_strain"][half, 1] < 0)
    runs = []
    for lateral in ("free", "free_3d"):
        r = LoadingRun(_rve_sim(), "x", lateral, record_every=25)
        r.advance(max_steps=400)
        runs.append(r)
    a, b = (r.curve for r in runs)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(runs[0].sim.particles.position, runs[1].sim.particles.position)


def test_free_plane_resumes_bit_identically_and_refuses_z():
    """A free_plane run exported by get_state continues exactly as the uninterrupted run (the mode
    lives in the controller slots); loading along z has no in-plane lateral axis."""
    from engine.errors import SetupError

    whole = LoadingRun(_rve_sim(), "y", "free_plane", record_every=25)
    whole.advance(max_steps=400)
    part = LoadingRun(_rve_sim(), "y", "free_plane", record_every=25)
    part.advance(max_steps=200)
    again = LoadingRun.from_state(part.get_state())
    again.advance(max_steps=200)
    assert np.array_equal(whole.curve["stress"], again.curve["stress"])
    assert np.array_equal(whole.sim.particles.position, again.sim.particles.position)
    with pytest.raises(SetupError, match="free_plane"):
        LoadingRun(make_sim((5, 5, 5)), "z", "free_plane")


def test_kernel_lateral_maps_spec_values():
    from engine.loading import kernel_lateral
    from engine.spec import SpecError, validate_spec

    table = {("auto", "brick_and_mortar"): "free_plane", ("auto", "bulk"): "free_3d",
             ("free", "brick_and_mortar"): "free_plane", ("free", "bulk"): "free_3d",
             ("free_3d", "brick_and_mortar"): "free_3d", ("free_3d", "bulk"): "free_3d",
             ("fixed", "brick_and_mortar"): "fixed", ("fixed", "bulk"): "fixed"}
    for (lateral, geometry), mode in table.items():
        assert kernel_lateral(lateral, geometry) == mode
    # the sequential-linear route has ε = 0 across only: 'auto' is that there
    assert kernel_lateral("auto", "brick_and_mortar", "sequential_linear") == "fixed"
    assert kernel_lateral("auto", "brick_and_mortar", "full") == "free_plane"
    assert kernel_lateral("auto", "brick_and_mortar", "implicit") == "fixed"
    with pytest.raises(ValueError):
        kernel_lateral("free_plane", "brick_and_mortar")  # a kernel mode, not a spec value
    with pytest.raises(ValueError):
        kernel_lateral("free", "cylinder")
    # the spec accepts "free_3d"; the sequential-linear route refuses every free lateral boundary
    assert validate_spec({"name": "a", "loading": {"lateral": "free_3d"}}).loading.lateral == "free_3d"
    with pytest.raises(SpecError, match="loading.lateral"):
        validate_spec({"name": "a", "loading": {"lateral": "free_plane"}})
    for lateral in ("free", "free_3d"):
        with pytest.raises(SpecError, match="loading.lateral"):
            validate_spec({"name": "a", "loading": {"lateral": lateral}, "solver": {"mode": "sequential_linear"}})


def test_lateral_metrics_and_friction_work_by_hand():
    """Exact comparisons: the functions pick values out of the arrays (and divide by the volume)."""
    from engine.metrics import friction_work, lateral_metrics

    stress = np.zeros((5, 6))
    stress[:, 0] = [0.0, 2e6, 5e6, 3e6, 1e6]  # Σ_xx: peak at index 2
    stress[:, 1] = [0.0, -1e5, 4e4, -3e5, 2e5]  # Σ_yy: -3e5 has the largest magnitude
    assert lateral_metrics(stress, 0) == {"lateral_stress_at_max": 4e4, "lateral_stress_max": -3e5}
    # transverse: the loaded column is Σ_yy (peak 2e5 at index 4), the lateral one Σ_xx (largest 5e6)
    assert lateral_metrics(stress, 1) == {"lateral_stress_at_max": 1e6, "lateral_stress_max": 5e6}
    assert lateral_metrics(stress, 0, lateral_col=2) == {"lateral_stress_at_max": 0.0, "lateral_stress_max": 0.0}
    assert lateral_metrics(np.zeros((0, 6)), 0) == {"lateral_stress_at_max": None, "lateral_stress_max": None}
    curve = {"friction_energy": np.array([0.0, 1e-12, 3e-12, 6e-12])}  # cumulative [J]
    assert friction_work(curve, 2e-15) == 6e-12 / 2e-15  # [J/m³]
    assert friction_work({"strain": np.zeros(2)}, 1.0) is None  # static / sequential-linear curves
    with pytest.raises(ValueError):
        friction_work(curve, 0.0)
