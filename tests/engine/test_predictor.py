"""The explicit route's quasi-static predictor (engine/predictor.py, `Simulation.set_predictor`).

What it must do: an intact linear network loaded with the predictor follows its equilibrium at a
fast rate (no kinetic energy, stress = C ε); a run to failure keeps the energy balance closed with
the predictor's work booked; the predicted default reaches the quasi-static limit the unpredicted
explicit route reaches only at a tight Eq 8 tolerance; and a checkpoint resumes bit-identically.
"""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.errors import SetupError
from engine.loading import LoadingRun
from engine.predictor import predictor_field
from engine.routes.base import static_moduli
from engine.routes.explicit import make_loading
from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
from engine.spec import SpecError, validate_spec
from tests.engine.test_runner import rve_spec


def _cell(n: int = 600, **solver):
    spec = rve_spec(n)
    spec["loading"] = {"directions": ["axial"], "max_strain": None, "lateral": "fixed"}
    spec["solver"] = {"mode": "full", **solver}
    sd = validate_spec(spec).model_dump(mode="json")
    sc = build_scene(sd)
    sn, st, sr = per_bond_parameters(sc.bond_phase, phase_bond_parameters(sd))
    return spec, sd, sc, sn, st, sr


@pytest.fixture(scope="module")
def cell():
    return _cell()


def _fast_elastic(cell, chi):
    """Load the intact cell to ε_xx = 5e-4 in 100 steps of 5e-6 (no rate control), ε = 0 across."""
    _, sd, sc, sn, st, sr = cell
    sim = make_loading(sc, sn, st, sr, sd, "axial").sim
    if chi is not None:
        sim.set_predictor(chi)
    run = LoadingRun(sim, "x", "fixed", max_strain=5e-4, strain_step_max=5e-6, strain_step_initial=5e-6,
                     adaptive=False, ke_tolerance=1.0)
    run.advance()
    return run


def test_an_intact_network_follows_its_equilibrium_at_a_fast_rate(cell):
    """With the predictor, 100 steps of 5e-6 leave Ẽ at 3e-12 (measured) and Σ_xx = C_11 ε within
    0.03 % (the kernel's finite strain against the linear solve); without it the same loading has
    Ẽ = 2e-5 and Σ_xx 20 % above C_11 ε (the lag of the slow modes). Bounds: Ẽ below 1e-9, three
    decades under the default tolerance 1e-6; the stress within 0.2 %, ten times the finite-strain
    difference, far below the 20 % the unpredicted loading shows."""
    _, sd, sc, sn, st, _ = cell
    static = static_moduli(sd, sc, sn, st)
    C = static["C"]
    with_pred = _fast_elastic(cell, predictor_field(static["network"], len(sc.radius)))
    without = _fast_elastic(cell, None)
    for run in (with_pred, without):
        assert run.steps == 100 and run.sim.eps[0] == pytest.approx(5e-4, rel=1e-12)
    c = with_pred.curve
    assert c["ke_normalized"].max() < 1e-9
    assert c["stress"][-1, 0] / (5e-4 * C[0, 0]) == pytest.approx(1.0, abs=2e-3)
    assert c["stress"][-1, 1] / (5e-4 * C[1, 0]) == pytest.approx(1.0, abs=2e-3)
    c0 = without.curve
    assert c0["ke_normalized"].max() > 1e-6 and c0["stress"][-1, 0] / (5e-4 * C[0, 0]) > 1.1


def test_predictor_field_shape_and_errors(cell):
    """chi is (3, n, 6); an axis the static solve did not solve (fixed lateral: ε_zz) is zero; a wrong
    shape or a non-finite entry is refused naming the predictor and the expected shape."""
    _, sd, sc, sn, st, _ = cell
    static = static_moduli(sd, sc, sn, st)
    chi = predictor_field(static["network"], len(sc.radius))
    assert chi.shape == (3, len(sc.radius), 6) and np.all(chi[2] == 0) and np.abs(chi[0]).max() > 0
    sim = make_loading(sc, sn, st, cell[5], sd, "axial").sim
    with pytest.raises(SetupError, match=r"predictor: expected a finite \(3, \d+, 6\) array"):
        sim.set_predictor(chi[:, :10])
    bad = chi.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(SetupError, match="predictor"):
        sim.set_predictor(bad)
    sim.set_predictor(None)
    assert not np.any(sim.chi)


@pytest.fixture(scope="module")
def runs():
    """The same 600-particle cell (E_i/E_t = 0.1) to failure: predicted at the default tolerance 1e-6
    throughout (no tolerance schedule, so that both routes load at the same tolerance; the schedule has
    its own tests, test_tolerance_schedule.py), unpredicted at 1e-6 and at 1e-8 (the quasi-static
    reference)."""
    out = {}
    for name, solver in {"predicted": {"predictor": "static", "peak_kinetic_energy_tolerance": 1e-6},
                         "plain": {"predictor": "none"},
                         "tight": {"predictor": "none", "kinetic_energy_tolerance": 1e-8}}.items():
        spec = _cell(**solver)[0]
        out[name] = engine.run(spec)
    return out


def test_the_predicted_route_reaches_the_quasi_static_limit_in_fewer_steps(runs):
    """Measured on this cell: predicted 7,000 steps, Σ_max −1.1 % against the tight reference (75,100
    steps); unpredicted at the same tolerance 11,000 steps, −0.8 %. Asserted: fewer steps than the
    unpredicted route at the same tolerance (the point of the predictor; measured 36 % fewer, asserted
    20 %), and Σ_max within 3 % of the reference (issue 23's bound for a default setting's bias; the
    trajectories are chaotic after the first break, so not to the digit) with the same regime."""
    p, plain, tight = (runs[k].summary for k in ("predicted", "plain", "tight"))
    assert p["predictor"] == "static" and plain["predictor"] == "none" and p["route"] == "explicit"
    assert p["steps"] < 0.8 * plain["steps"]
    assert p["sigma_max"] == pytest.approx(tight["sigma_max"], rel=0.03)
    assert p["regime"] == tight["regime"]
    # the moduli of the summary are the static solve's, whatever the route's loading
    assert p["E_x"] == tight["E_x"]


def test_the_energy_balance_closes_with_the_predictor_work(runs):
    """Work = stored + kinetic + friction + damping + released + residual with the predictor's work on
    the input side: measured 0.16 % of the work (the same order as without the predictor, 0.17 %);
    bound 1 % (issue 23's). The predictor's own work is small, since it moves particles along an
    equilibrium: measured −0.3 % of the cell's work; bound 2 %."""
    p = runs["predicted"]
    c = p.curves["axial"]
    assert p.summary["energy_balance_error"] < 0.01
    assert abs(c["work_predictor"][-1]) < 0.02 * c["work_cell"][-1]
    assert np.all(runs["plain"].curves["axial"]["work_predictor"] == 0)


def test_spec_predictor_field():
    """solver.predictor: 'auto' (the default) is 'static' on mode auto and 'none' on mode full; a value
    outside the three is refused naming the field and the allowed values."""
    from engine.routes.base import predictor_of

    assert predictor_of(validate_spec({"name": "p"}).model_dump()) == "static"
    assert predictor_of(validate_spec({"name": "p", "solver": {"mode": "full"}}).model_dump()) == "none"
    assert predictor_of(validate_spec({"name": "p", "solver": {"mode": "full", "predictor": "static"}})
                        .model_dump()) == "static"
    with pytest.raises(SpecError) as exc:
        validate_spec({"name": "p", "solver": {"predictor": "linear"}})
    assert "solver.predictor = 'linear'" in str(exc.value) and "'auto', 'static', 'none'" in str(exc.value)
