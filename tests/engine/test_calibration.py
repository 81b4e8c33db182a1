"""The measured calibration (engine/calibration.py, engine/data/calibration.json) and its inverse.

Fast suite: the table's provenance, the inverse's range errors, and round trips at small n with
tolerances sized to that n (a fresh packing, seeds the table was not measured on). Validation
suite (`-m validation`): the issue-4 acceptance at 7000 particles, mean of 5 fresh seeds.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from engine import ENGINE_VERSION
from engine.calibration import (
    CALIBRATION_PATH,
    PACKING,
    CalibrationRangeError,
    bond_parameters,
    load_table,
)
from engine.calibration_measure import measure_strength
from engine.errors import SetupError
from engine.static_solve import BondNetwork, youngs_modulus_and_poisson


@pytest.fixture(scope="module")
def table():
    return load_table()


def _fresh(n: int, seed: int):
    from engine.packing import make_packing

    return make_packing(n, seed=seed, box_aspect=tuple(PACKING["box_aspect"]), kappa=PACKING["kappa"],
                        dispersion=PACKING["dispersion"])


def _static(pk, params: dict) -> tuple[float, float]:
    net = BondNetwork(pk.position, pk.radius, pk.box, pk.pairs, params["sigma_n"], params["sigma_t"],
                      columns=(0, 1, 2))
    return youngs_modulus_and_poisson(net.C, "x")


def test_table_records_its_provenance() -> None:
    data = json.loads(CALIBRATION_PATH.read_text(encoding="utf-8"))
    assert data["engine_version"] == ENGINE_VERSION
    assert data["packing"]["kappa"] == 1.075 and data["packing"]["box_aspect"] == [10.0, 1.0, 1.0]
    assert data["seeds"] and data["resolution"]["n"] > 0 and "note" in data["resolution"]
    assert len(data["packing_stats"]) == len(data["seeds"])
    # The packings are the paper's (Sec. 2.4): Z_b·D near 4.34.
    assert 4.1 < data["Z_b_D"] < 4.5
    assert data["command"].startswith("python -m engine.calibration --regenerate")
    # Issue 4: measured at the paper's resolution, 5 seeds at 7000 particles, elastic and strength
    assert data["resolution"]["n"] >= 7000 and data["resolution"]["strength_n"] >= 7000
    assert len(data["seeds"]) >= 5 and len(data["strength"]["seeds"]) >= 5
    # the strength α grid brackets every ν of [0, 0.3] (interpolated, never held constant)
    t = load_table()
    assert t.strength_alpha.min() <= t.alpha_for_nu(0.3) and t.alpha_for_nu(0.0) <= t.strength_alpha.max()


def test_pure_shear_section_is_isotropic() -> None:
    """Sec. 2.5's pure shear: the static G of the packings equals E/(2(1 + ν)) of their tension test
    within 2% (isotropic random packings: measured +0.3%), and τ_max/σ_Rc is a strength of the same
    order as the tensile one (measured 0.400 against 0.435)."""
    sh = json.loads(CALIBRATION_PATH.read_text(encoding="utf-8"))["shear"]
    assert sh["n"] >= 7000 and len(sh["seeds"]) >= 5
    for g, giso in zip(sh["G_over_sigma_n"], sh["G_isotropic_over_sigma_n"], strict=True):
        assert g == pytest.approx(giso, rel=0.02)
    assert all(0.3 < v < 0.5 for v in sh["strength_over_sigma_rc"])


def test_reachable_range_covers_the_acceptance_range(table) -> None:
    lo, hi = table.nu_range
    assert lo <= 0.0 and hi >= 0.3  # issue 4: any ν in [0, 0.3]


def test_inverse_reproduces_the_grid_nodes(table) -> None:
    # At a measured node the inverse returns the node's α and Ẽ exactly (interpolation, no fit).
    k = int(np.argmin(np.abs(table.alpha - 0.21)))
    p = bond_parameters(1.0e11, float(table.nu[k]), 1.0e9, table)
    assert p["alpha"] == pytest.approx(table.alpha[k], rel=1e-9)
    assert p["sigma_n"] == pytest.approx(1.0e11 / table.e_over_sigma_n[k], rel=1e-9)
    assert p["sigma_t"] == pytest.approx(p["alpha"] * p["sigma_n"], rel=1e-12)
    assert set(p) >= {"sigma_n", "sigma_t", "strength", "alpha"}


@pytest.mark.parametrize("nu", [-0.5, 0.45, 0.34])
def test_poisson_ratio_out_of_range_is_a_clear_error(table, nu: float) -> None:
    lo, hi = table.nu_range
    with pytest.raises(CalibrationRangeError) as err:
        bond_parameters(1.0e11, nu, 1.0e9, table)
    msg = str(err.value)
    assert "poisson_ratio" in msg and f"{lo:.3f}" in msg and f"{hi:.3f}" in msg
    assert isinstance(err.value, SetupError)  # an input error: never retried by the worker


@pytest.mark.parametrize("bad", [dict(E=-1.0), dict(E=float("nan")), dict(strength=0.0)])
def test_non_physical_input_is_rejected(table, bad: dict) -> None:
    args = {"E": 1.0e11, "nu": 0.2, "strength": 1.0e9} | bad
    with pytest.raises(SetupError):
        bond_parameters(args["E"], args["nu"], args["strength"], table)


@pytest.mark.parametrize(("E", "nu"), [(1.0e9, 0.0), (4.0e11, 0.2), (1.0e12, 0.3)])
def test_elastic_round_trip_small_n(table, E: float, nu: float) -> None:
    """Requested (E, ν) → bond parameters → static solve on a fresh 2000-particle packing."""
    p = bond_parameters(E, nu, 1.0e9, table)
    e_meas, nu_meas = [], []
    for seed in (21, 22):  # not among the table's seeds
        e1, n1 = _static(_fresh(2000, seed), p)
        e_meas.append(e1)
        nu_meas.append(n1)
    # Against the 7000-particle table, the thin 10:1:1 box of 2000 particles (13 R across) is
    # softer at small α: measured −1.0%, −1.1%, −3.0% for ν = 0, 0.2, 0.3 (seeds 21-22), with a
    # seed scatter of ~2% at this n. 6% covers both; ν (measured offsets ≤ 0.007) within 0.02.
    # (At 1000 particles the ν = 0.3 offset is −7.9%: too close to any useful bound.)
    assert np.mean(e_meas) == pytest.approx(E, rel=0.06)
    assert np.mean(nu_meas) == pytest.approx(nu, abs=0.02)


def test_strength_round_trip_small_n(table) -> None:
    """Requested Σ → σ_Rc → explicit tension to failure on a fresh 1000-particle packing."""
    E, nu, sigma = 4.0e11, 0.2, 5.3e9
    p = bond_parameters(E, nu, sigma, table)
    pk = _fresh(1000, 23)
    r = measure_strength(pk, p["alpha"], p["E_over_sigma_n"], sigma_n=p["sigma_n"], max_wall_s=300)
    assert r["finished"]
    got = r["strength_over_sigma_rc"] * p["strength"]
    # The peak comes within a few bond breaks of the first one (brittle, weakest link), so one
    # small sample scatters: at n = 1000, seeds 23, 24, 25 gave −2%, −7%, −17% against the
    # 7000-particle table. 25% is the fast-suite bound; the validation suite checks 10% at 7000.
    assert got == pytest.approx(sigma, rel=0.25)


# ---------------------------------------------------------------------------------------------
# Validation: the issue-4 acceptance at the paper's resolution
# ---------------------------------------------------------------------------------------------

@pytest.mark.validation
@pytest.mark.timeout(4 * 3600)  # 5 packings of 7000 particles, static solves and runs to failure
@pytest.mark.parametrize(("E", "nu", "sigma"), [(4.0e11, 0.2, 5.3e9), (1.0e9, 0.0, 1.0e7), (1.0e12, 0.3, 1.0e10)])
def test_acceptance_round_trip_7000(table, E: float, nu: float, sigma: float) -> None:
    """E within 3%, ν within 0.02, strength within 10% (mean of 5 fresh seeds at 7000 particles)."""
    p = bond_parameters(E, nu, sigma, table)
    es, nus, ss = [], [], []
    for seed in range(101, 106):
        pk = _fresh(7000, seed)
        e1, n1 = _static(pk, p)
        es.append(e1)
        nus.append(n1)
        r = measure_strength(pk, p["alpha"], p["E_over_sigma_n"], sigma_n=p["sigma_n"], max_wall_s=3600)
        assert r["finished"]
        ss.append(r["strength_over_sigma_rc"] * p["strength"])
    print(f"E {np.mean(es) / E - 1:+.2%}, nu {np.mean(nus) - nu:+.4f}, strength {np.mean(ss) / sigma - 1:+.2%}")
    assert np.mean(es) == pytest.approx(E, rel=0.03)
    assert np.mean(nus) == pytest.approx(nu, abs=0.02)
    assert np.mean(ss) == pytest.approx(sigma, rel=0.10)
