"""The sequential-linear route (engine.sequential_linear): linear solves between bond breaks.

Fast checks on a small RVE: the first break is the exact linear solution, the in-place updated
network equals a fresh solve of the bonds left, and `solver.mode = "sequential_linear"` runs end to
end through engine.run and the HDF5 writer. The comparison with the explicit route at a tight Eq 8
tolerance is in the validation suite (it needs ~10⁵ explicit steps).
"""

from __future__ import annotations

import copy
import json

import h5py
import numpy as np
import pytest

import engine
from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
from engine.sequential_linear import SequentialLinearRun
from engine.spec import validate_spec
from engine.static_solve import BondNetwork, first_break_stress


def rve_spec(n: int = 2000, rho0: float = 2.5, e_ratio: float = 0.1) -> dict:
    """ρ = 6, φ = 0.75, 3 layers: a coarse RVE whose first breaks are in the interface."""
    return {"name": "sequential linear", "geometry": {"type": "brick_and_mortar", "aspect_ratio": 6.0,
                                                       "overlap_ratio": rho0 / 6.0, "tablet_fraction": 0.75,
                                                       "thickness_layers": 3},
            "tablet": {"young_modulus": 1e11, "poisson_ratio": 0.2, "strength": 2e7},
            "interface": {"young_modulus": e_ratio * 1e11, "poisson_ratio": 0.2, "strength": 2e7 / 6},
            "loading": {"directions": ["axial"]}, "discretization": {"particles": n, "seed": 1},
            "solver": {"mode": "sequential_linear", "max_breaks": 80}}


@pytest.fixture(scope="module")
def scene():
    sd = validate_spec(rve_spec()).model_dump(mode="json")
    sc = build_scene(sd)
    sn, st, sr = per_bond_parameters(sc.bond_phase, phase_bond_parameters(sd))
    return sc, sn, st, sr


def test_first_break_is_the_linear_solution(scene) -> None:
    sc, sn, st, sr = scene
    run = SequentialLinearRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, "x", max_breaks=1)
    run.advance()
    net = BondNetwork(sc.position, sc.radius, sc.box, sc.pairs, sn, st, columns=(0,), solver="direct")
    ref = first_break_stress(net, sr, "x", "fixed")
    c = run.curve
    # CG stops at a relative residual of 1e-6: bond forces, hence the critical strain, to ~1e-5
    assert c["strain"][-1] == pytest.approx(ref["strain"], rel=1e-5)
    assert c["stress"][-1, 0] == pytest.approx(ref["stress"], rel=1e-5)
    assert int(np.flatnonzero(~np.isnan(run.broken_at_strain))[0]) == ref["bond"]
    # the intact stiffness column agrees with the direct factorisation
    assert run.C_intact[:3] == pytest.approx(net.C[:3, 0], rel=1e-5)


def test_updated_network_equals_a_fresh_solve(scene) -> None:
    """25 bonds removed in place (CSR values, K_qe, K_ee) give the same stiffness as a new network
    of the bonds left: the update bookkeeping is exact (rel 1e-5: the CG tolerance)."""
    sc, sn, st, sr = scene
    run = SequentialLinearRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, "x", max_breaks=25)
    run.advance()
    assert run.steps == 25 and run.reason == "max_breaks"
    broken = ~np.isnan(run.broken_at_strain)
    assert broken.sum() == 25  # one bond per event
    c = run.curve
    assert np.all(np.diff(c["strain"]) >= 0)  # strain control: never unloads
    total = c["broken_interface"] + c["broken_tablet"] + c["broken_mixed"]
    assert total[-1] == 25 and np.all(np.diff(total) >= 0)
    keep = ~broken
    fresh = BondNetwork(sc.position, sc.radius, sc.box, sc.pairs[keep], sn[keep], st[keep], columns=(0,),
                        solver="direct")
    run._solve()  # the last event's network (advance stops before solving it)
    now = run.stress_per_strain() * run._s0
    assert now[:3] == pytest.approx(fresh.C[:3, 0], rel=1e-5)
    assert now[0] < run.C_intact[0]  # breaking bonds softens the cell


def test_sequential_linear_mode_end_to_end(tmp_path) -> None:
    s = rve_spec()
    s["loading"]["directions"] = ["axial", "transverse"]
    reports = []
    res = engine.run(copy.deepcopy(s), progress=reports.append)
    sm = res.summary
    assert sm["route"] == "sequential_linear" and sm["curves_route"] == "sequential_linear"
    assert sm["timings"]["compile"] == 0.0  # no Numba kernel runs on this route
    # E_x, E_y from the event curves' elastic slopes equal the static route's (same linear network;
    # rel 1e-5 is the CG tolerance)
    assert sm["E_x"] == pytest.approx(sm["E_x_static"], rel=1e-5)
    assert sm["E_y"] == pytest.approx(sm["E_y_static"], rel=1e-5)
    sl = sm["sequential_linear"]["axial"]
    assert sl["events"] == sm["directions"]["axial"]["steps"] >= 50
    assert sl["residual"] <= 1e-4 and sl["cg_iterations"] > 0
    assert sm["sigma_init"] is not None and 0 < sl["first_break_stress"] <= sm["sigma_init"] <= sm["sigma_max"]
    assert sm["regime"] in (1, 2, 3)
    assert reports and reports[-1]["fraction"] <= 1.0
    out = res.write_hdf5(tmp_path / "sl.h5")
    with h5py.File(out) as f:
        stored = json.loads(f.attrs["summary"])
        assert stored["route"] == "sequential_linear"
        g = f["curves/axial"]
        strain, stress = g["strain"][:], g["stress"][:]
        assert stress.shape[1] == 6 and len(strain) == sl["events"] + 2 + (sl["end_reason"] == "failure complete")
        at = f["bonds/broken_at_strain"][:]
        assert np.count_nonzero(~np.isnan(at)) == sl["events"]


def test_max_strain_stops_before_the_next_break(scene) -> None:
    sc, sn, st, sr = scene
    first = SequentialLinearRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, "x",
                                max_breaks=3)
    first.advance()
    e1, e3 = first.curve["strain"][2], first.curve["strain"][-1]  # strains of the 1st and 3rd breaks
    cap = 0.5 * (e1 + e3) if e3 > e1 else 1.01 * e1
    run = SequentialLinearRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, "x",
                              max_breaks=100, max_strain=cap)
    run.advance()
    c = run.curve
    assert run.reason == "max_strain"
    assert c["strain"][-1] == cap and np.all(c["strain"][:-1] <= cap)
    assert 1 <= run.steps < 100 and np.nanmax(run.broken_at_strain) <= cap


def test_free_lateral_faces_are_refused() -> None:
    from engine.spec import SpecError

    s = rve_spec()
    s["loading"]["lateral"] = "free"
    with pytest.raises(SpecError, match="loading.lateral"):
        validate_spec(s)
    bulk = {"name": "b", "geometry": {"type": "bulk"}, "discretization": {"particles": 500},
            "solver": {"mode": "sequential_linear"}}
    with pytest.raises(SpecError, match="loading.lateral = 'auto'"):
        validate_spec(bulk)
    bulk["loading"] = {"lateral": "fixed"}
    validate_spec(bulk)  # a bulk sample with its lateral strains held is fine


@pytest.mark.validation
@pytest.mark.timeout(3600)
def test_matches_the_explicit_route_at_a_tight_tolerance() -> None:
    """ρ = 10, ρ0 = 2.5, φ = 0.87, E_i/E_t = 0.1, Σ_i/Σ_t = 1/6, 4,000 particles (the hard-case cell):
    the explicit route at Eq 8 tolerance 1e-8 and the sequential-linear route give the same break
    strains and Σ_init, Σ_max within 3 % (measured: −1.3 %, −1.6 %; the sorted strains of the first 50
    breaks within 4.4 %, the 1st, 10th, 25th and 50th within 1.7 %; the explicit route keeps a small
    dynamic lag, records its curve every few steps and has friction on the broken bonds, hence 3 % and
    6 % rather than tighter). At the spec default 1e-6 the explicit Σ_init is
    27 % higher (0.387 against 0.305 Σ_t): the lag of a loose tolerance, not the bond model."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_hard_cases import rho10

    s = rho10(4000, 2.5, 0.1)
    s["loading"]["lateral"] = "fixed"  # the sequential-linear route's only boundary
    s["solver"]["kinetic_energy_tolerance"] = 1e-8
    ex = engine.run(copy.deepcopy(s))
    s["solver"]["kinetic_energy_tolerance"] = 1e-6
    loose = engine.run(copy.deepcopy(s))
    s["solver"] = {"mode": "sequential_linear", "max_breaks": 200}
    sl = engine.run(copy.deepcopy(s))
    print(f"\nSigma_init/Sigma_t: explicit 1e-6 {loose.summary['sigma_init'] / 2e7:.3f}, explicit 1e-8 "
          f"{ex.summary['sigma_init'] / 2e7:.3f}, sequential linear {sl.summary['sigma_init'] / 2e7:.3f}")
    # a loose tolerance lags behind equilibrium: the bonds see their load late, so Σ_init comes out high
    assert loose.summary["sigma_init"] > ex.summary["sigma_init"]
    assert sl.summary["sigma_init"] == pytest.approx(ex.summary["sigma_init"], rel=0.03)
    assert sl.summary["sigma_max"] == pytest.approx(ex.summary["sigma_max"], rel=0.03)
    a = np.sort(ex.bonds["broken_at_strain"][~np.isnan(ex.bonds["broken_at_strain"])])[:50]
    b = np.sort(sl.bonds["broken_at_strain"][~np.isnan(sl.bonds["broken_at_strain"])])[:50]
    assert np.max(np.abs(a / b - 1)) < 0.06
