"""The Eq 8 tolerance schedule of the default route (`engine.loading.LoadingRun`, spec
`solver.peak_kinetic_energy_tolerance`, `solver.tail_stress_fraction`).

What it must do: where the strengths are read (until Σ_init's N bonds have broken, and while the
loaded stress is near its running peak) the run is the tight-tolerance run itself, step for step; in
the post-peak tail it loads at the loose tolerance, in fewer steps; the schedule survives a
checkpoint; the spec's default is the schedule on the default route and one tolerance on the paper's
loading (`mode = "full"`, the reference).
"""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine import config
from engine import integrate as K
from engine.loading import LoadingRun
from engine.routes.base import peak_tolerance_of
from engine.routes.explicit import make_loading
from engine.runner import build_scene, per_bond_parameters, phase_bond_parameters
from engine.spec import SpecError, validate_spec
from tests.engine.test_runner import rve_spec


def _spec(**solver):
    """The 600-particle nacre-like cell (E_i/E_t = 0.1) loaded transversely to failure, the free
    lateral default: its peak comes at ~15 % of the run and a long post-peak tail follows (measured:
    the stress falls below 0.8 of the peak at record 70 of 596 at tolerance 1e-7)."""
    spec = rve_spec(600)
    spec["loading"] = {"directions": ["transverse"], "max_strain": None}
    spec["solver"] = {"mode": "full", "predictor": "static", **solver}
    return spec


@pytest.fixture(scope="module")
def runs():
    """The schedule (default 1e-7 near the peak, 1e-6 in the tail) and one tolerance 1e-7 throughout."""
    return {"schedule": engine.run(_spec()),
            "tight": engine.run(_spec(kinetic_energy_tolerance=1e-7))}


def _first_tail_record(curve) -> int:
    """The first record at which the schedule's rule is in the tail: at least init_broken_bonds broken
    and the transverse stress below tail_stress_fraction of its running peak."""
    s = curve["stress"][:, 1]
    nb = curve["broken_interface"] + curve["broken_tablet"] + curve["broken_mixed"]
    tail = (nb >= config.INIT_BROKEN_BONDS) & (s < config.TAIL_STRESS_FRACTION * np.maximum.accumulate(s))
    assert tail.any(), "the cell must have a post-peak tail for this test to test anything"
    return int(np.argmax(tail))


def test_the_schedule_is_the_tight_run_up_to_the_tail(runs):
    """Up to and including the record where the tail begins, every curve of the schedule is the 1e-7 run's,
    bit for bit (the same tolerance, hence the same trajectory), so Σ_init and Σ_max, which are read
    there, are the tight run's exactly; after it the trajectories part."""
    a, b = runs["schedule"].curves["transverse"], runs["tight"].curves["transverse"]
    k = _first_tail_record(b)
    assert k == _first_tail_record(a) and k > 10
    for key in ("step", "strain", "stress", "broken_interface", "broken_tablet", "ke_normalized", "work_cell"):
        assert np.array_equal(a[key][: k + 1], b[key][: k + 1]), key
    sa, sb = runs["schedule"].summary["directions"]["transverse"], runs["tight"].summary["directions"]["transverse"]
    assert sa["sigma_max"] == sb["sigma_max"] and sa["sigma_init"] == sb["sigma_init"]
    assert sa["strain_at_max"] < float(a["strain"][k])


def test_the_tail_runs_at_the_loose_tolerance_in_fewer_steps(runs):
    """Measured: 16,050 steps against the tight run's 29,800, the dissipated energy +3.1 % and the
    friction work equal to 4 digits. Asserted: at most 0.7 of the tight run's steps (the point of the
    schedule; measured 0.54), the dissipated energy within 10 % (one seed: the tail's trajectory is
    chaotic; the paired-seed bias is in docs/benchmarks.md) and the same regime."""
    a, b = runs["schedule"].summary, runs["tight"].summary
    assert a["steps"] < 0.7 * b["steps"]
    da, db = a["directions"]["transverse"], b["directions"]["transverse"]
    assert da["dissipated_energy"] == pytest.approx(db["dissipated_energy"], rel=0.10)
    assert a["regime"] == b["regime"] and da["end_reason"] == db["end_reason"] == "failure complete"
    assert a["energy_balance_error"] < 0.01


def test_the_kernel_tolerance_follows_the_rule_and_survives_a_checkpoint():
    """Record by record the kernel's tolerance is 1e-7 before the tail and 1e-6 in it; a run stopped in
    the tail and resumed from its state keeps the tail tolerance and ends on the uninterrupted run's
    curves exactly."""
    sd = validate_spec(_spec()).model_dump(mode="json")
    sc = build_scene(sd)
    sn, st, sr = per_bond_parameters(sc.bond_phase, phase_bond_parameters(sd))

    def fresh() -> LoadingRun:
        return make_loading(sc, sn, st, sr, sd, "transverse")

    lr = fresh()
    assert lr.sim.ctrl[K.C_TOL] == 1e-7 and lr.ke_tolerance == 1e-6
    seen, state = set(), None
    while not lr.finished:
        lr.advance(max_steps=lr.record_every)
        s, nb = lr.curve["stress"][-1, 1], lr.sim.broken_count
        in_tail = nb >= config.INIT_BROKEN_BONDS and s < config.TAIL_STRESS_FRACTION * lr.peak_stress
        assert lr.sim.ctrl[K.C_TOL] == (1e-6 if in_tail else 1e-7)
        seen.add(in_tail)
        if in_tail and state is None and not lr.finished:
            state = lr.get_state()
    assert seen == {True, False} and state is not None
    resumed = LoadingRun.from_state(state)
    assert resumed.sim.ctrl[K.C_TOL] == 1e-6 and resumed.peak_ke_tolerance == 1e-7
    resumed.advance()
    for key in ("step", "strain", "stress", "ke_normalized"):
        assert np.array_equal(resumed.curve[key], lr.curve[key]), key


def test_spec_default_and_range():
    """null (default): min(1e-7, kinetic_energy_tolerance) with the static predictor, no schedule on the
    paper's loading; an explicit value is used as given; out of range is refused naming the field."""
    def of(solver):
        return peak_tolerance_of(validate_spec({"name": "p", "solver": solver}).model_dump())

    assert of({}) == 1e-7
    assert of({"kinetic_energy_tolerance": 1e-8}) == 1e-8
    assert of({"mode": "full"}) is None
    assert of({"mode": "full", "predictor": "static"}) == 1e-7
    assert of({"mode": "full", "peak_kinetic_energy_tolerance": 3e-7}) == 3e-7
    with pytest.raises(SpecError) as exc:
        validate_spec({"name": "p", "solver": {"peak_kinetic_energy_tolerance": 0.5}})
    assert "solver.peak_kinetic_energy_tolerance = 0.5" in str(exc.value)
    with pytest.raises(SpecError) as exc:
        validate_spec({"name": "p", "solver": {"tail_stress_fraction": 0.0}})
    assert "solver.tail_stress_fraction = 0.0" in str(exc.value)
