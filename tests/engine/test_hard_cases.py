"""Numerical stability on hard cases (issue 8). Fast checks run in the default suite; the full
cases are `validation`-marked (minutes each; `make validation`), and their measured numbers are in
docs/benchmarks.md ("Hard cases").

Each case states its tolerance and why. Strengths of the fracture cases are scaled to
Σ_t/E_t = 2e-4 (bench/validation_rve.py docstring: ratios, hence Σ/Σ_t and the regime, are
invariant in the small-strain limit; the runs need fewer steps).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import engine
from engine.errors import SetupError, SimulationError

E_T, S_T = 4.0e11, 2e-4 * 4.0e11  # alumina tablet modulus, scaled tablet strength [Pa]


def alumina(n: int, s_i_over_s_t: float, seed: int = 1, **solver) -> dict:
    return {"name": "hard case", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 14.0, "overlap_ratio": 0.25,
                                              "tablet_fraction": 0.9, "thickness_layers": 3},
            "tablet": {"young_modulus": E_T, "poisson_ratio": 0.2, "strength": S_T},
            "interface": {"young_modulus": 0.1 * E_T, "poisson_ratio": 0.2, "strength": s_i_over_s_t * S_T},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": n, "seed": seed},
            "solver": {"mode": "full", "kinetic_energy_tolerance": 1e-6, **solver}}


def rho10(n: int, rho0: float, e_ratio: float, seed: int = 1, predictor: str = "none") -> dict:
    return {"name": "hard case", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 10.0,
                                              "overlap_ratio": rho0 / 10.0, "tablet_fraction": 0.87,
                                              "thickness_layers": 3},
            "tablet": {"young_modulus": 1e11, "poisson_ratio": 0.2, "strength": 2e7},
            "interface": {"young_modulus": e_ratio * 1e11, "poisson_ratio": 0.2, "strength": 2e7 / 6},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": n, "seed": seed},
            "solver": {"mode": "full", "kinetic_energy_tolerance": 1e-6, "predictor": predictor}}


def report(case: str, **values) -> None:
    """One line per hard case for docs/benchmarks.md (`pytest -m validation ... -s`)."""
    print(f"\nHARD CASE | {case} | " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                                           for k, v in values.items()), flush=True)


def finite_summary(sm: dict) -> None:
    for k in ("sigma_max", "strain_at_max", "dissipated_energy", "residual_stress", "energy_balance_error"):
        assert sm[k] is not None and math.isfinite(sm[k]), k


# ---------------------------------------------------------------------------------------------
# Near-critical time step (fast)
# ---------------------------------------------------------------------------------------------

def test_time_step_above_the_limit_is_refused() -> None:
    from dem_helpers import make_sim

    sim = make_sim((4, 4, 4), strength=np.inf)
    from engine.simulation import Simulation

    b = sim.bonds
    with pytest.raises(SetupError, match="stability limit"):
        Simulation(sim.particles.position, sim.particles.radius, sim.box, b.pairs, b.sigma_n, b.sigma_t,
                   b.strength, dt=1.0001 * sim.dt_critical)


def test_time_step_factor_outside_the_range_names_the_field() -> None:
    from engine.spec import SpecError, validate_spec

    s = alumina(9500, 0.1)
    s["solver"]["time_step_factor"] = 1.2
    with pytest.raises(SpecError, match="time_step_factor"):
        validate_spec(s)


@pytest.mark.parametrize("predictor", ["none", "static"])
def test_near_critical_time_step_never_diverges_silently(predictor: str) -> None:
    """At the largest allowed factor (0.95 of the setup bound) a fracture run with contacts either
    finishes with a finite summary and a closed energy balance, or stops with SimulationError
    naming the step: it never returns NaN. Energy balance bound 5 %: the released-energy
    bookkeeping of breaks is exact, the residual is the trapezoid work of the affine steps (2 %
    measured on alumina at the default factor). The same with the static predictor (the default
    route to failure, engine/predictor.py): its moves are booked as work in the balance."""
    from dem_helpers import make_sim

    from engine.loading import LoadingRun
    from engine.predictor import predictor_field
    from engine.static_solve import BondNetwork

    sim = make_sim((10, 6, 6), strength=2e9, dt_safety=0.95)
    if predictor == "static":
        b, p = sim.bonds, sim.particles
        net = BondNetwork(p.position, p.radius, sim.box, b.pairs, b.sigma_n, b.sigma_t, columns=(0, 1, 2),
                          solver="direct")
        sim.set_predictor(predictor_field(net, sim.n))
    run = LoadingRun(sim, "x", "fixed", record_every=50)
    try:
        run.advance(max_steps=100000)
    except SimulationError as e:
        assert "step" in str(e)
        return
    cv = run.curve
    assert np.all(np.isfinite(cv["stress"])) and np.all(np.isfinite(cv["kinetic_energy"]))
    assert sim.broken_count > 0
    w = np.max(np.abs(cv["work_cell"]))
    assert np.max(np.abs(cv["energy_residual"])) < 0.05 * w


# ---------------------------------------------------------------------------------------------
# Validation-marked full cases
# ---------------------------------------------------------------------------------------------

@pytest.mark.validation
@pytest.mark.timeout(3600)
def test_stiffness_contrast_1e_3() -> None:
    """E_i/E_t = 1e-3 (ρ = 10, k = 0.5, φ = 0.87, 4 layers): the time step is set by the tablets (the
    same dt as at E_i/E_t = 0.1, to 1e-9: the stiffest modes are tablet bonds), so the soft
    interface relaxes ~30x slower per step and the explicit route needs that many more steps; the
    static route (AMG-CG: ~5x the iterations of E_i/E_t = 0.1) gives the moduli. At 80,000 particles
    (the interface 3.3 particle diameters thick) E_y is within 10 % of corrected Eq 27 and E_x within
    −1 % to +9 % of the continuum FE of the same cell (the DEM interface of a few particles is stiffer
    than a continuum: +18 % at 20,000, docs/validation.md). The static solve's energy balance is its
    relative residual (stored energy = work exactly for a linear solve): below 1e-8."""
    from engine.continuum import cell_moduli
    from engine.rve import rve_sizing

    n = 80000
    s = rho10(n, 5.0, 1e-3)
    s["geometry"]["thickness_layers"] = 4
    s["loading"]["directions"] = ["axial", "transverse"]
    s["solver"] = {"mode": "moduli"}
    sm = engine.run(copy.deepcopy(s)).summary
    gap = 1.0 / rve_sizing(10.0, 0.87, 4, n, overlap_ratio=0.5).tablet_thickness_d
    fe = cell_moduli(10.0, 0.5, 0.87, 1.0, 0.2, 1e-3, 0.2, gap_width=gap)
    dt_soft, dt_ref = dt_critical(rho10(4000, 5.0, 1e-3)), dt_critical(rho10(4000, 5.0, 0.1))
    report("stiffness contrast 1e-3", particles=sm["particles"], E_x_over_E_t=sm["E_x"] / 1e11, E_x_FE=fe.E_x,
           E_y=sm["E_y"], E_y_Eq27=sm["analytic"]["E_y_bertoldi"], dt_ratio=dt_soft / dt_ref,
           wall_s=sm["timings"]["solve"], static_residual=sm.get("static_residual", float("nan")))
    assert sm["E_y"] == pytest.approx(sm["analytic"]["E_y_bertoldi"], rel=0.10)
    # Measured (not re-run with this window): seed 1 +2.5 % (0.0652 vs FE 0.0637, docs/benchmarks.md
    # "Hard cases"); the same cell at 80,000, seeds 1-3, +4.1 % ± 1.5 % (docs/validation.md, soft
    # interface; per seed +2.4, +4.9, +4.9 %): mean ± 3 std is −0.3 % to +8.4 %, so [−1 %, +9 %].
    assert 0.99 * fe.E_x < sm["E_x"] / 1e11 < 1.09 * fe.E_x
    assert dt_soft == pytest.approx(dt_ref, rel=1e-9)
    if sm.get("static_residual") is not None:
        assert sm["static_residual"] < 1e-8


def dt_critical(spec: dict) -> float:
    """Stability limit 2/ω_max [s] of the scene of `spec` (the engine's own bound)."""
    from engine.routes.explicit import make_loading
    from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
    from engine.spec import validate_spec

    sd = validate_spec(spec).model_dump(mode="json")
    scene = build_scene(sd)
    sn, st, sr = per_bond_parameters(scene.bond_phase, phase_bond_parameters(sd))
    return make_loading(scene, sn, st, sr, sd, "axial").sim.dt_critical


@pytest.mark.validation
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("predictor", ["none", "static"])
def test_avalanche_at_4_gpa(predictor: str) -> None:
    """Σ_i = 4 GPa (Σ_i/Σ_t = 0.755, regime 3): the tablets fail in one avalanche. No NaN; the
    loading was held while the burst decayed (Eq 8: the controller's hold counter); halving the
    strain step moves Σ_max by under 3 % (the quasi-static limit is reached). On the paper's loading
    and with the static predictor (the default route to failure)."""
    from engine import config

    res = engine.run(copy.deepcopy(alumina(9500, 4.0 / 5.3, predictor=predictor)))
    sm = res.summary
    finite_summary(sm)
    cv = res.curves["axial"]
    assert np.max(cv["ke_normalized"]) > 1e-6  # a burst happened
    assert sm["regime"] == 3
    slow = alumina(9500, 4.0 / 5.3, predictor=predictor)
    slow["solver"]["strain_step_max"] = config.STRAIN_STEP_MAX / 2  # half the strain rate cap
    sm2 = engine.run(copy.deepcopy(slow)).summary
    finite_summary(sm2)
    report(f"avalanche 4 GPa, predictor {predictor}", particles=sm["particles"],
           sigma_max_over_S_t=sm["sigma_max"] / S_T,
           sigma_max_half_step_over_S_t=sm2["sigma_max"] / S_T, shift=sm2["sigma_max"] / sm["sigma_max"] - 1,
           max_ke_normalized=float(np.max(cv["ke_normalized"])), steps=int(sm["steps"]),
           regime=sm["regime"], energy_balance=sm["energy_balance_error"],
           energy_balance_half_step=sm2["energy_balance_error"])
    assert sm2["sigma_max"] == pytest.approx(sm["sigma_max"], rel=0.03)
    assert sm["energy_balance_error"] < 0.05 and sm2["energy_balance_error"] < 0.05


@pytest.mark.validation
@pytest.mark.timeout(5400)
@pytest.mark.parametrize("predictor", ["none", "static"])
def test_overlap_near_critical_has_no_jump(predictor: str) -> None:
    """ρ0 from 2.5 to 4 around (ρ0)_c = Σ_t/(2Σ_i) = 3 (ρ = 10, E_i/E_t = 0.1, 4,000 particles, mean
    of 3 seeds): Σ_init and Σ_max move by less than 15 % between neighbouring ρ0 (no spurious switch
    of the failure mode); every run's energy balance error is under 5 % (the trapezoid work of the
    affine steps; 0.1-1 % measured on the alumina runs). The seed scatter of Σ_init at this setting
    (damping 0.7, tolerance 1e-6) is 1-4 % (measured), well below the 15 % step asserted."""
    seeds = (1, 2, 3)
    vals = []
    for rho0 in (2.5, 3.0, 3.5, 4.0):
        sms = [engine.run(rho10(4000, rho0, 0.1, seed=seed, predictor=predictor)).summary for seed in seeds]
        for sm in sms:
            finite_summary(sm)
            assert sm["energy_balance_error"] < 0.05
        vals.append({"rho0": rho0, "sigma_max": float(np.mean([sm["sigma_max"] for sm in sms])),
                     "sigma_init": float(np.mean([sm["sigma_init"] for sm in sms])),
                     "sigma_init_std": float(np.std([sm["sigma_init"] for sm in sms], ddof=1)),
                     "regimes": [sm["regime"] for sm in sms],
                     "energy": max(sm["energy_balance_error"] for sm in sms)})
        v = vals[-1]
        report(f"overlap near critical, predictor {predictor}", rho0=rho0, sigma_max_over_S_t=v["sigma_max"] / 2e7,
               sigma_init_over_S_t=v["sigma_init"] / 2e7, sigma_init_std_over_S_t=v["sigma_init_std"] / 2e7,
               regimes=v["regimes"], energy_balance=v["energy"])
    for a, b in zip(vals[:-1], vals[1:], strict=True):
        assert abs(b["sigma_max"] / a["sigma_max"] - 1) < 0.15
        assert abs(b["sigma_init"] / a["sigma_init"] - 1) < 0.15


@pytest.mark.validation
@pytest.mark.timeout(3600)
def test_thinnest_interface_converges() -> None:
    """φ = 0.9 at 4 layers is the thinnest interface the resolution allows (1 diameter at 12,483
    particles): E_x and E_y move by under 5 % from 40,000 to 80,000 particles (static route, AMG-CG
    to relative residual 1e-10: the solve's error is far below the 5 %)."""
    out = []
    for n in (40000, 80000):
        s = alumina(n, 0.1)
        s["geometry"]["thickness_layers"] = 4
        s["solver"] = {"mode": "moduli"}
        s["loading"]["directions"] = ["axial", "transverse"]
        sm = engine.run(s).summary
        out.append(sm)
        report("thinnest interface", particles=sm["particles"], bonds=sm["bonds"], E_x=sm["E_x"], E_y=sm["E_y"],
               wall_s=sm["timings"]["solve"], static_residual=sm.get("static_residual", float("nan")))
    assert out[1]["E_x"] == pytest.approx(out[0]["E_x"], rel=0.05)
    assert out[1]["E_y"] == pytest.approx(out[0]["E_y"], rel=0.05)
