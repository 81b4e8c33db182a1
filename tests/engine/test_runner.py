"""engine.run end to end on small scenes: summary keys, HDF5 layout, elastic part, checkpoint resume.

These are small (hundreds to a few thousand particles) so they run in the fast suite; the physics
acceptance at the paper's resolution is in the validation suite.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import engine
from engine.metrics import TABLET_CUT_SHARE

SUMMARY_KEYS = {
    "E_x", "E_y", "sigma_init", "sigma_max", "strain_at_max", "dissipated_energy", "regime", "broken_bonds",
    "particles", "bonds", "bond_coordination", "density", "interface_thickness_diameters", "steps",
    "wall_time_s", "timings", "engine_version", "analytic", "calibration",
}
ANALYTIC_KEYS = {"E_x_barthelat", "E_x_begley", "E_y_bertoldi", "sigma_init_uniform", "sigma_init_shear_lag"}


def bulk_spec(n: int = 600, seed: int = 1) -> dict:
    return {
        "name": "bulk",
        "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
        "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 1.0e9},
        "loading": {"directions": ["axial"], "max_strain": None},
        "discretization": {"particles": n, "seed": seed},
    }


def rve_spec(n: int = 1500) -> dict:
    """A coarse RVE that fails at a small strain (Σ/E = 3e-3) with a looser Eq 8 tolerance (1e-6):
    small enough for the fast suite; the paper's resolution is in the validation suite."""
    return {
        "name": "small RVE",
        "geometry": {"type": "brick_and_mortar", "aspect_ratio": 6, "overlap_ratio": 0.5,
                     "tablet_fraction": 0.75, "thickness_layers": 3},
        "tablet": {"young_modulus": 1.0e11, "poisson_ratio": 0.2, "strength": 3.0e8},
        "interface": {"young_modulus": 1.0e10, "poisson_ratio": 0.2, "strength": 5.0e7},
        "loading": {"directions": ["axial", "transverse"], "max_strain": None},
        "discretization": {"particles": n, "seed": 1},
        "solver": {"kinetic_energy_tolerance": 1e-6},
    }


class MemoryCheckpoint:
    """A checkpoint store in memory that asks the engine to stop after its first save."""

    interval_s = 0.05  # save after the first 50 ms of loading: well before a 400-particle run ends

    def __init__(self, stop_after_save: bool) -> None:
        self.state = None
        self.stop_after_save = stop_after_save
        self.saves = 0

    def load(self):
        return self.state

    def save(self, state):
        self.state = state
        self.saves += 1
        if self.stop_after_save:
            raise KeyboardInterrupt  # stands for a killed worker: the saved state is all that survives


def test_bulk_run_summary_and_hdf5(tmp_path):
    res = engine.run(bulk_spec())
    s = res.summary
    assert SUMMARY_KEYS <= set(s), SUMMARY_KEYS - set(s)
    assert ANALYTIC_KEYS <= set(s["analytic"])
    assert s["regime"] is None  # bulk has no regime
    # D: the packing is densified affinely to exactly D_final = 0.65 (Fig. 3c); rel 1e-9 is rounding
    assert s["density"] == pytest.approx(0.65, rel=1e-9)
    # The calibrated engine must return the requested modulus. Measured on this spec, seeds 1-20:
    # E = (1.002 ± 0.029) × requested (0.963-1.069; seed 1: 1.021), so 9% = mean offset + 3 std.
    assert s["E"] == pytest.approx(1.0e11, rel=0.09)
    # A brittle bulk sample fails near its calibrated tensile strength. Measured, seeds 1-20:
    # Σ_max = (1.048 ± 0.060) × requested (0.883-1.128; seed 1: 1.078; seeds 1-3 alone scatter only
    # 0.007, too few to size it): the window is mean ± 3 std about that mean, which lies 5% above
    # the request at 600 particles (the calibration's strength is measured at 7,000).
    assert 0.87e9 < s["sigma_max"] < 1.23e9
    assert s["steps"] > 0 and s["wall_time_s"] > 0
    out = res.write_hdf5(tmp_path / "r.h5")
    with h5py.File(out) as f:
        for key in ("spec", "summary", "status", "engine_version", "created", "finished"):
            assert key in f.attrs
        stored = json.loads(f.attrs["summary"])
        assert stored["particles"] == s["particles"]
        # DESIGN: timings holds packing, compile, solve and io, in the file's summary too
        assert {"packing", "compile", "solve", "io"} <= set(stored["timings"])
        assert stored["timings"]["io"] == s["timings"]["io"] >= 0
        g = f["curves/axial"]
        for key in ("strain", "stress", "broken_interface", "broken_tablet", "kinetic_energy"):
            assert key in g
        assert g["stress"].shape[1] == 6
        for key in ("particles/position", "particles/radius", "particles/phase", "particles/broken_bonds",
                    "bonds/pairs", "bonds/phase", "bonds/broken_at_strain"):
            assert key in f
        at = f["bonds/broken_at_strain"][:]
        assert np.isnan(at).any() and (~np.isnan(at)).any()  # some bonds broke, most did not


def test_checkpoint_resume_is_bit_identical():
    straight = engine.run(bulk_spec(400, seed=2))
    ck = MemoryCheckpoint(stop_after_save=True)
    with pytest.raises(KeyboardInterrupt):
        engine.run(bulk_spec(400, seed=2), checkpoint=ck)
    assert ck.state is not None
    ck.stop_after_save = False
    resumed = engine.run(bulk_spec(400, seed=2), checkpoint=ck)
    assert resumed.summary["resumed_from_checkpoint"]
    for key, arr in straight.curves["axial"].items():
        np.testing.assert_array_equal(arr, resumed.curves["axial"][key], err_msg=key)


@pytest.fixture(scope="module")
def small_rve_run():
    return engine.run(rve_spec())


def test_small_rve_end_to_end(small_rve_run):
    res = small_rve_run
    s = res.summary
    assert SUMMARY_KEYS <= set(s)
    assert s["regime"] in (1, 2, 3)
    # the regime rule's tablet-cut test: one span share per tablet row, 1 whole, 0 cut through
    spans = s["directions"]["axial"]["tablet_span_share"]
    assert len(spans) == 2 and all(0.0 <= v <= 1.0 for v in spans)
    assert s["tablets_cut"] == sum(v < TABLET_CUT_SHARE for v in spans)
    if s["regime"] != 3:  # interface initiation: regime 2 exactly when a tablet was cut
        assert (s["regime"] == 2) == (s["tablets_cut"] > 0)
    # D of the packing the cell was carved from (exactly 0.65 by construction); was NaN for RVEs
    assert s["density"] == pytest.approx(0.65, rel=1e-9)
    assert s["E_x"] > s["E_y"] > 0  # Fig. 6: the RVE is stiffer along the tablets
    c = res.curves["axial"]
    broken = c["broken_interface"] + c["broken_tablet"]
    elastic = broken == 0
    # The elastic part is monotone and linear until the first breaks. The recorded stress carries
    # residual inertia (Eq 8 tolerance 1e-6 here: fluctuations of ~2% of the peak between records 50
    # steps apart), so monotonicity is asserted on the mean stress in 8 equal strain bins up to 80%
    # of the largest elastic stress, and linearity by the fit through the origin (R^2 > 0.98).
    e, sx = c["strain"][elastic], c["stress"][elastic, 0]
    lower = sx <= 0.8 * sx.max()
    edges = np.linspace(0.0, e[lower].max(), 9)
    which = np.digitize(e[lower], edges[1:-1])
    binned = np.array([sx[lower][which == b].mean() for b in range(8) if np.any(which == b)])
    assert len(binned) >= 6 and np.all(np.diff(binned) > 0)
    slope = (e @ sx) / (e @ e)
    r2 = 1 - np.sum((sx - slope * e) ** 2) / np.sum((sx - sx.mean()) ** 2)
    assert slope > 0 and r2 > 0.98
    assert set(s["broken_bonds"]) == {"interface", "tablet", "mixed"}


def test_each_direction_starts_from_the_intact_sample(small_rve_run):
    """An axial run alone gives the axial curve of the axial + transverse run exactly (each direction
    loads its own copy of the intact sample): the speed-vs-error reference rows rely on it
    (bench/speed_vs_error.py, axial to failure + static moduli). Exact: the same kernels on the
    same inputs are deterministic for a given thread count."""
    spec = rve_spec()
    spec["loading"]["directions"] = ["axial"]
    alone = engine.run(spec)
    both = small_rve_run.curves["axial"]
    assert set(alone.curves) == {"axial"}
    for k in ("strain", "stress", "broken_interface", "broken_tablet", "broken_mixed"):
        assert np.array_equal(alone.curves["axial"][k], both[k]), k
    for k in ("sigma_init", "sigma_max", "strain_at_max", "dissipated_energy", "regime"):
        assert alone.summary[k] == small_rve_run.summary[k], k


def test_a_full_run_reports_its_explicit_moduli_error_against_the_static_solve(small_rve_run):
    """solver.elastic_check = 'static' (the default): a full run also solves the intact network, and
    `elastic_route_error` is the explicit slopes' relative error against it. The static moduli are
    those of a `moduli` run of the same spec (same packing, same solver: equal to 1e-9)."""
    s = small_rve_run.summary
    spec = rve_spec()
    spec["solver"]["mode"] = "moduli"
    st = engine.run(spec).summary
    assert s["E_x_static"] == pytest.approx(st["E_x"], rel=1e-9)
    assert s["E_y_static"] == pytest.approx(st["E_y"], rel=1e-9)
    # DESIGN: E_x, E_y are the quasi-static values of the network (the static solve's); the explicit
    # slopes carry their own names, and their error is against the static values (exact arithmetic)
    assert s["E_x"] == s["E_x_static"] and s["E_y"] == s["E_y_static"] and s["moduli_source"] == "static"
    assert s["elastic_route_error"]["E_x"] == pytest.approx(s["E_x_explicit"] / s["E_x_static"] - 1.0, rel=1e-12)
    assert s["elastic_route_error"]["E_y"] == pytest.approx(s["E_y_explicit"] / s["E_y_static"] - 1.0, rel=1e-12)
    assert s["timings"]["static_check"] > 0.0 and s["static_residual"] < 1e-6
    # 'none' skips it: no static keys, no time spent on it; E_x is then the explicit slope
    spec = rve_spec()
    spec["loading"] = {"directions": ["axial"], "max_strain": 2e-4}
    spec["solver"].update(elastic_check="none", mode="full")
    s = engine.run(spec).summary
    assert "E_x_static" not in s and "elastic_route_error" not in s and "static_check" not in s["timings"]
    assert s["route"] == "explicit" and s["route_reason"] == "solver.mode = 'full' (asked for)"


def test_a_failed_static_check_does_not_fail_the_explicit_run(monkeypatch):
    """The check is a by-product: if its linear solve raises (injected here), the explicit run still
    ends with its own results, and the summary says why the check is missing."""
    import engine.routes.explicit as explicit

    def broken(*_args, **_kwargs):
        raise RuntimeError("singular stiffness (injected)")

    monkeypatch.setattr(explicit, "static_moduli", broken)
    spec = rve_spec()
    spec["loading"] = {"directions": ["axial"], "max_strain": 2e-4}
    spec["solver"] = {"mode": "full"}
    s = engine.run(spec).summary
    assert s["steps"] > 0 and s["sigma_max"] > 0
    assert s["elastic_route_error"] is None and "E_x_static" not in s
    assert s["elastic_check_failed"] == "RuntimeError: singular stiffness (injected)"


def test_moduli_mode_uses_the_static_solve():
    """solver.mode = "moduli": no time stepping, the calibrated E and ν come back from the static solve."""
    spec = bulk_spec(600, seed=3)
    spec["solver"] = {"mode": "moduli"}
    s = engine.run(spec).summary
    assert s["steps"] == 0 and s["timings"]["compile"] == 0.0
    # 600 particles: seed-to-seed scatter of E is a few percent (calibration table at 3,000), so 10%;
    # ν scatters by ~0.01 at this n, so 0.03.
    assert s["E"] == pytest.approx(1.0e11, rel=0.10)
    assert s["nu"] == pytest.approx(0.2, abs=0.03)


def test_compile_warm_up_covers_both_kernel_variants():
    """`timings.compile` must hold the whole compile: the warm-up loads (or compiles) the threaded
    kernel as well as the thread-free copy small scenes use. Warming the copy only left a ~15 s cold
    compile of the threaded kernel inside the first large run's solve time. A fresh interpreter, so
    that no other test has compiled either variant already."""
    import subprocess
    import sys

    code = ("from engine import runner; from engine import integrate as K; runner._compile_time(); "
            "print(len(K.run_steps.signatures), len(K.run_steps_serial.signatures))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=600)
    threaded, serial = (int(v) for v in out.stdout.split())
    assert threaded >= 1 and serial >= 1, out.stdout


@pytest.mark.parametrize("loading, solver", [({"max_strain": 1e-5}, {}), ({"max_strain": None}, {"max_steps": 1})])
def test_a_run_stopped_before_its_second_record_still_gives_a_summary(loading, solver):
    """The smallest valid max_strain and max_steps: the run stops after a few steps (one curve
    record, or none before the final one). It used to raise ValueError after the run ("a loading
    curve needs at least two points"), which the worker took for an infrastructure fault and
    retried; now the curve holds the last state and E comes from the one point (a line through the
    origin: the cell starts stress-free)."""
    spec = bulk_spec(400)
    spec["loading"].update(loading)
    spec["solver"] = {**solver, "mode": "full"}  # the explicit route's stop (auto would solve statically)
    s = engine.run(spec).summary
    assert 0 < s["steps"] <= 50
    c = s["directions"]["axial"]
    assert c["steps"] == s["steps"] and np.isfinite(c["sigma_max"]) and c["sigma_max"] > 0
    assert s["E"] is not None and s["E"] > 0
    if "max_strain" in loading and loading["max_strain"]:
        # 36-40 steps: far inside the elastic range. Measured on this spec, seeds 1-10: E = (1.001 ±
        # 0.041) × requested (0.928-1.047; seed 1: 1.039): 13% = mean offset + 3 std at 400 particles.
        assert s["E"] == pytest.approx(1.0e11, rel=0.13)


def test_bulk_without_an_axial_test_reports_null_E_and_nu():
    spec = bulk_spec(400)
    spec["loading"] = {"directions": ["transverse"], "max_strain": 1e-4}
    s = engine.run(spec).summary
    assert s["E"] is None and s["nu"] is None  # keys present (DESIGN: E and nu from the axial test)
    assert s["directions"]["transverse"]["sigma_max"] > 0


def test_auto_route_chooses_from_what_the_spec_asks():
    """solver.mode = "auto" (the default): a loading that stays below the linear first-break strain is
    answered by the static solve, exactly (no steps, no compile), with the stress the explicit route
    reaches at the same strain; a loading to failure goes to the explicit route. The bulk sample
    (Σ/E = 1e-2) first breaks at 1.0e-2 strain by the linear solve, so 1e-4 is far below it."""
    spec = bulk_spec(600, seed=3)
    spec["loading"]["max_strain"] = 1e-4
    auto = engine.run(spec)
    s = auto.summary
    assert s["route"] == "static" and "first-break strain" in s["route_reason"]
    assert s["steps"] == 0 and s["timings"]["compile"] == 0.0 and s["broken_bonds"]["tablet"] == 0
    # the static line is the quasi-static limit: its end stress is E ε exactly (lateral stresses free)
    assert s["sigma_max"] == pytest.approx(s["E"] * 1e-4, rel=1e-12)
    spec["solver"] = {"mode": "full"}
    full = engine.run(spec).summary
    assert full["route"] == "explicit" and full["steps"] > 0 and full["broken_bonds"]["tablet"] == 0
    # the explicit route at Eq 8's default tolerance, same packing: +0.32 % measured (its dynamic,
    # finite-strain path); 1 % holds that with margin and catches a wrong line or lateral boundary
    assert full["sigma_max"] == pytest.approx(s["sigma_max"], rel=0.01)
    assert full["E"] == s["E"]  # the quasi-static E of the same network (static solve, elastic_check)
    spec = bulk_spec(400)
    spec["solver"] = {"max_steps": 1}
    s = engine.run(spec).summary
    assert s["route"] == "explicit" and s["route_reason"].startswith("loading to failure")


@pytest.mark.parametrize("ratio", [1e-3, 5e-4, 1e-2, 0.1])
def test_auto_loads_to_failure_on_the_predicted_explicit_route(ratio):
    """solver.mode = auto, loading to failure: the explicit route with the static predictor at every
    E_i/E_t (measured the cheapest route to failure from 1e-3 to 0.1: docs/benchmarks.md, time to
    solution by route), and on a bulk sample; `solver.predictor = 'none'` is said in the reason."""
    from engine.routes.base import choose
    from engine.spec import validate_spec

    spec = rve_spec()
    spec["interface"] = {**spec["interface"], "young_modulus": ratio * spec["tablet"]["young_modulus"]}
    spec["interface"]["strength"] = min(spec["interface"]["strength"], 0.2 * spec["interface"]["young_modulus"])
    sd = validate_spec(spec).model_dump(mode="json")
    mode, why, static = choose(sd, None, None, None, None, ["axial"])
    assert (mode, static) == ("full", None)
    assert why.startswith("loading to failure") and "with the static predictor" in why
    spec["solver"] = {"predictor": "none"}
    sd = validate_spec(spec).model_dump(mode="json")
    assert "without a predictor" in choose(sd, None, None, None, None, ["axial"])[1]
    bulk = validate_spec(bulk_spec(400)).model_dump(mode="json")
    assert choose(bulk, None, None, None, None, ["axial"])[0] == "full"
