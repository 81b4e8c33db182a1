"""The implicit route (engine.implicit, `solver.mode = "implicit"`): Newton equilibrium per state.

Fast checks on a coarse RVE (600 particles, the cell of tests/engine/test_runner.py): the route's
loading slope is the static solve's C, its first break is the sequential-linear route's (both are
the exact linear solution before any break), every accepted state is in equilibrium to the
tolerance, the energy balance closes, the free lateral boundary holds plane strain, and the whole
run agrees with the explicit route. The comparison with the explicit route at a tight Eq 8
tolerance (1e-8, ~10⁵ steps) is in the validation suite.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_runner import MemoryCheckpoint
from test_runner import rve_spec as runner_rve_spec

import engine
from engine.implicit import ImplicitRun
from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
from engine.sequential_linear import SequentialLinearRun
from engine.spec import validate_spec
from engine.static_solve import BondNetwork


def rve_spec(n: int = 600) -> dict:
    """ρ = 6, k = 0.5, φ = 0.75, 3 layers, E_i/E_t = 0.1, Σ/E = 3e-3: the cell of test_runner, axial only."""
    spec = runner_rve_spec(n)
    # ε = 0 across: 'auto' on this route, and pinned so that the explicit route compares on it
    spec.update(name="implicit RVE", loading={"directions": ["axial"], "max_strain": None, "lateral": "fixed"},
                solver={"mode": "implicit"})
    return spec


@pytest.fixture(scope="module")
def scene():
    sd = validate_spec(rve_spec()).model_dump(mode="json")
    sc = build_scene(sd)
    sn, st, sr = per_bond_parameters(sc.bond_phase, phase_bond_parameters(sd))
    return sd, sc, sn, st, sr


@pytest.fixture(scope="module")
def implicit_run():
    return engine.run(rve_spec())


def test_slope_and_first_break_are_the_linear_solution(scene):
    """Before the first break the network is linear: the route's stress per strain is column x of the
    static C, and its first break is the sequential-linear route's (strain and stress). Both solve the
    same equations by CG to 1e-10 (this route) and 1e-6 (the sequential-linear one), so 1e-5."""
    sd, sc, sn, st, sr = scene
    run = ImplicitRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, direction="x")
    while not np.isfinite(run.broken_at_strain).any():
        run.advance(max_events=1)
    c = run.curve
    seq = SequentialLinearRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, direction="x",
                              max_breaks=1)
    seq.advance()
    s_curve = seq.curve
    net = BondNetwork(sc.position, sc.radius, sc.box, sc.pairs, sn, st, columns=(0,), solver="direct")
    k = 1  # the first loaded state is before any break
    assert c["broken_interface"][k] + c["broken_tablet"][k] + c["broken_mixed"][k] == 0
    assert c["stress"][k, 0] / c["strain"][k] == pytest.approx(net.C[0, 0], rel=1e-5)
    first = int(np.flatnonzero(np.isfinite(run.broken_at_strain))[0])
    assert run.broken_at_strain[first] == pytest.approx(s_curve["strain"][2], rel=1e-5)
    assert np.isfinite(seq.broken_at_strain[first])  # the same bond breaks first


def test_every_state_is_in_equilibrium_and_the_energy_balance_closes(implicit_run):
    """Issue 23: relative force residual ≤ 1e-6 (the route's tolerance) at every accepted state; work
    = stored + released + friction within 1 % of the work (measured ~1e-5: the balance is exact for
    affine increments, the residual is the slipping contacts' secant iterations)."""
    s = implicit_run.summary
    c = implicit_run.curves["axial"]
    assert s["route"] == "implicit" and s["steps"] == s["implicit"]["axial"]["solves"] > 0
    assert np.all(c["ke_normalized"] <= 1e-6) and np.all(c["kinetic_energy"] == 0)
    assert s["energy_balance_error"] < 0.01
    assert c["work_cell"][-1] > 0 and c["released_energy"][-1] > 0
    # a run to failure: the peak, broken bonds of the interface, friction of broken bonds in contact
    d = s["directions"]["axial"]
    assert d["sigma_max"] > d["sigma_init"] > 0 and s["broken_bonds"]["interface"] > 0
    assert d["friction_work"] > 0 and s["regime"] in (1, 2, 3)
    # the whole failure: on this cell a break after the peak leaves a block held by slipping contacts,
    # where Newton finds no equilibrium and the relaxation (FIRE) reaches it
    assert d["end_reason"] == "failure complete"
    assert s["implicit"]["axial"]["relaxation_iterations"] > 0


def test_against_the_explicit_route(implicit_run):
    """Same spec on the explicit route (Eq 8 tolerance 1e-6, its default): measured on this cell
    Σ_max +0.9 %, Σ_init −2.1 % (implicit against explicit), the same regime. The explicit route at
    its default is itself a few % from its quasi-static limit on Σ (docs/benchmarks.md), so 5 %.
    The dissipated energy is not compared here: the explicit route's default is +30 % from its own
    quasi-static limit on W on this cell (docs/benchmarks.md, time to solution)."""
    spec = rve_spec()
    spec["solver"] = {"mode": "full"}
    ex = engine.run(spec).summary
    im = implicit_run.summary
    assert im["sigma_max"] == pytest.approx(ex["sigma_max"], rel=0.05)
    assert im["sigma_init"] == pytest.approx(ex["sigma_init"], rel=0.05)
    assert im["regime"] == ex["regime"]
    assert im["E_x"] == ex["E_x"]  # the static solve of the same network on both routes


def test_plane_strain_free_lateral(scene):
    """loading.lateral = "free" on an RVE: ε_zz = 0 exactly and the in-plane lateral stress zero to the
    equilibrium tolerance (≤ 1 % of the axial stress asserted, issue 20), through the first breaks."""
    sd, sc, sn, st, sr = scene
    run = ImplicitRun(sc.position, sc.radius, sc.box, sc.pairs, sn, st, sr, sc.bond_phase, direction="x",
                      lateral="free_plane")
    while np.sum(np.isfinite(run.broken_at_strain)) < 10:
        run.advance(max_events=5)
    c = run.curve
    assert np.all(c["lateral_strain"][:, 1] == 0.0)  # ε_zz (the lateral strains are y, z)
    assert np.all(c["lateral_strain"][1:, 0] < 0.0)  # the Poisson contraction along y
    axial = np.abs(c["stress"][1:, 0])
    assert np.all(np.abs(c["stress"][1:, 1]) <= 0.01 * axial)
    assert np.all(np.abs(c["stress"][1:, 2]) > 0.05 * axial)  # plane strain: Σ_zz carries the constraint


def test_soft_interface_to_failure_at_the_quasi_static_limit():
    """The hard case of tests/engine/test_hard_cases.py::test_stiffness_contrast_1e_3 on this route:
    E_i/E_t = 1e-3 (Σ_t/E_t = 5e-4, Σ_i/Σ_t = 1/6: `soft` of bench/time_to_solution.py, 600
    particles), where the explicit route needs ~10⁶ steps at Eq 8 tolerance 1e-8. To complete failure
    (the relaxation carries it past the states Newton does not reach), every accepted state in
    equilibrium, the energy balance closed; Σ_max against the sequential-linear route, the other
    quasi-static solution of the same network (no friction, contact only by the break rule): measured
    +0.1 % (docs/benchmarks.md), both solved to ≤ 1e-6, so 1 %."""
    from bench.time_to_solution import case_spec

    spec = case_spec("soft", 600)
    im = engine.run({**spec, "solver": {"mode": "implicit"}})
    seq = engine.run({**spec, "solver": {"mode": "sequential_linear"}}).summary
    s, c = im.summary, im.curves["axial"]
    assert s["directions"]["axial"]["end_reason"] == "failure complete"
    assert np.all(c["ke_normalized"] <= 1e-6)
    assert s["energy_balance_error"] < 0.01
    assert s["sigma_max"] == pytest.approx(seq["sigma_max"], rel=0.01)


def test_checkpoint_resume_reaches_the_same_states(implicit_run):
    """A run stopped after its first checkpoint (the worker killed) and resumed from it: the same
    states as the uninterrupted run. Not to the last digit: the resumed run refactors the tangent,
    where the uninterrupted one carries its factor's updates, so CG's round-off differs (~1e-13); the
    states agree to the equilibrium tolerance, measured 2e-8 of the peak stress on this cell, so the
    curves are compared to 1e-6 of the peak and the broken bonds exactly."""
    ck = MemoryCheckpoint(stop_after_save=True)
    with pytest.raises(KeyboardInterrupt):
        engine.run(rve_spec(), checkpoint=ck)
    assert ck.state is not None and ck.state["runner.current"] == "axial"
    ck.stop_after_save = False
    resumed = engine.run(rve_spec(), checkpoint=ck)
    assert resumed.summary["resumed_from_checkpoint"] and ck.saves >= 1
    a, b = implicit_run.curves["axial"], resumed.curves["axial"]
    peak = float(np.max(a["stress"][:, 0]))
    assert len(a["strain"]) == len(b["strain"])
    np.testing.assert_allclose(b["stress"][:, 0], a["stress"][:, 0], rtol=0, atol=1e-6 * peak)
    np.testing.assert_array_equal(b["broken_interface"], a["broken_interface"])
    np.testing.assert_array_equal(b["broken_tablet"], a["broken_tablet"])
    sa, sb = implicit_run.summary["directions"]["axial"], resumed.summary["directions"]["axial"]
    assert sb["dissipated_energy"] == pytest.approx(sa["dissipated_energy"], rel=1e-6)
    assert sb["friction_work"] == pytest.approx(sa["friction_work"], rel=1e-6)


def test_mindlin_tangential_contact():
    """contact.tangential = 'mindlin' on this route (broken bonds in contact stick with k_t = 2(1 − ν)/(2 − ν)
    k_n): the run reaches failure with friction, the energy balance closes within 1 % as with the bond's
    k_t, and the peak is that of the explicit route with the same law within 5 % (as above)."""
    spec = rve_spec()
    spec["contact"] = {"tangential": "mindlin"}
    im = engine.run(spec).summary
    spec["solver"] = {"mode": "full"}
    ex = engine.run(spec).summary
    d = im["directions"]["axial"]
    assert im["route"] == "implicit" and d["end_reason"] == "failure complete" and d["friction_work"] > 0
    assert im["energy_balance_error"] < 0.01
    assert im["sigma_max"] == pytest.approx(ex["sigma_max"], rel=0.05)
