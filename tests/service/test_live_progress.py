"""The trace of a running job, its honest estimate (contract.progress), the figures drawn from it
(backend.live), the units of the plots (backend.units) and the compare view's spec diff."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from backend.compare import differing_fields
from backend.live import live_figures
from backend.units import scale_for, scaled
from contract.progress import (
    UNKNOWN_CHANGING,
    UNKNOWN_MEASURING,
    UNKNOWN_TO_FAILURE,
    Estimator,
    append_trace,
    read_trace,
    replay,
)

DATA = Path(__file__).parent / "data"


def capped(cap: float | None, directions: tuple[str, ...] = ("axial",)) -> dict:
    return {"loading": {"directions": list(directions), "max_strain": cap}}


def test_to_failure_has_no_eta_but_says_what_is_known() -> None:
    est = Estimator(capped(None))
    for i in range(20):
        out = est.update({"direction": "axial", "strain": 1e-4 * i, "stress": 1e7 * min(i, 12), "broken_bonds": i},
                         1000.0 + i)
    assert out["eta_s"] is None and out["eta_unknown"] == UNKNOWN_TO_FAILURE
    assert out["strain_fraction"] is None  # no fraction by strain either: the cap is only a safety stop
    assert out["peak_stress"] == pytest.approx(1.2e8)  # the peak so far, not the current stress (1.2e8 too here)
    assert out["strain_rate"] == pytest.approx(1e-4)  # strain per second over the window
    assert out["direction_index"] == 0 and out["directions"] == 1


def test_capped_eta_is_the_remaining_strain_over_the_rate() -> None:
    est = Estimator(capped(1e-3, ("axial", "transverse")))
    out = est.update({"direction": "axial", "strain": 0.0, "stress": 0.0}, 0.0)
    assert out["eta_s"] is None and out["eta_unknown"] == UNKNOWN_MEASURING  # one report: no rate yet
    # 1e-5 strain per second; at t = 20 s strain 2e-4: the rest of axial (8e-4) and transverse (1e-3)
    for t in range(1, 21):
        out = est.update({"direction": "axial", "strain": 1e-5 * t, "stress": 1e6 * t}, float(t))
    assert out["eta_s"] == pytest.approx((8e-4 + 1e-3) / 1e-5)
    assert out["strain_fraction"] == pytest.approx(0.1)  # (0 + 0.2) / 2
    # the next direction measures its own rate again
    out = est.update({"direction": "transverse", "strain": 0.0, "stress": 0.0}, 120.0)
    assert out["eta_s"] is None and out["direction_index"] == 1 and out["peak_stress"] == 0.0
    assert out["strain_fraction"] == pytest.approx(0.5)


def test_eta_waits_for_ten_percent_of_the_first_direction() -> None:
    est = Estimator(capped(1.0))
    for t in range(10):
        out = est.update({"direction": "axial", "strain": 1e-3 * t, "stress": 1.0}, float(t))
    assert out["eta_s"] is None and out["eta_unknown"] == UNKNOWN_MEASURING


def test_trace_appends_reads_and_resumes(tmp_path) -> None:
    path = tmp_path / "trace.jsonl"
    for i in range(5):
        append_trace(path, {"direction": "axial", "strain": 1e-4 * i, "stress": 1e6 * i, "broken_bonds": 0,
                            "step": 10 * i}, 100.0 + i, attempt=1)
    append_trace(path, {"direction": None, "strain": 0.0}, 99.0, attempt=1)  # before loading: not a point
    # a second attempt resumes from a checkpoint at strain 2e-4: its points replace those it covers
    for i in (2, 3):
        append_trace(path, {"direction": "axial", "strain": 1e-4 * i, "stress": 1e6 * i, "step": 10 * i}, 200.0 + i,
                     attempt=2)
    append_trace(path, {"direction": "transverse", "strain": 1e-4, "stress": 5e5}, 300.0, attempt=2)
    with open(path, "a") as f:
        f.write('{"d": "transverse", "e": 0.0')  # a line cut by a crash: skipped
    trace = read_trace(path)
    assert list(trace) == ["axial", "transverse"]
    assert [(p["e"], p["a"]) for p in trace["axial"]] == [(0.0, 1), (1e-4, 1), (2e-4, 2), (pytest.approx(3e-4), 2)]
    assert len(trace["transverse"]) == 1
    assert read_trace(tmp_path / "none.jsonl") == {}
    rows = replay(trace, capped(None, ("axial", "transverse")))
    assert len(rows) == 5 and all(r["eta_s"] is None for r in rows)


def test_live_figures_every_direction_in_display_units() -> None:
    trace = {"axial": [{"d": "axial", "e": 1e-4 * i, "s": 2e7 * i, "b": 20 * i, "t": i} for i in range(6)],
             "transverse": [{"d": "transverse", "e": 1e-4 * i, "s": 1e7 * i, "b": 0, "t": 10 + i} for i in range(3)]}
    figs = live_figures(trace, init_broken_bonds=50)
    ss = figs["stress_strain"]
    names = [t["name"] for t in ss["data"]]
    assert "axial (σ_xx, live)" in names and "transverse (σ_yy, live)" in names  # the finished one too
    axial = ss["data"][names.index("axial (σ_xx, live)")]
    assert axial["x"][-1] == pytest.approx(0.05) and axial["y"][-1] == pytest.approx(100.0)  # % and MPa
    assert ss["layout"]["xaxis"]["title"]["text"] == "strain [%]"
    assert ss["layout"]["yaxis"]["title"]["text"] == "stress [MPa]"
    init = ss["data"][names.index("Σ_init")]
    assert init["x"] == [pytest.approx(0.03)]  # the first point with >= 50 broken bonds (60 at i = 3)
    assert figs["broken_bonds"]["layout"]["yaxis"]["title"]["text"] == "broken bonds [count]"
    json.dumps(figs)  # plain JSON for the page


def test_units_pick_the_prefix_the_data_need() -> None:
    assert scale_for("interface.young_modulus", [2e10, 4e10]) == (1e9, "GPa")
    assert scale_for("interface.strength", [5e6, 5e7]) == (1e6, "MPa")
    assert scale_for("dissipated_energy", [3.2e5]) == (1e3, "kJ/m³")
    assert scale_for("strain_at_max") == (0.01, "%")
    assert scale_for("nu", [0.2]) == (1.0, "–")
    assert scale_for("sigma_init", [None, None]) == (1e6, "MPa")  # no value yet: the usual unit
    assert scale_for("dissipated_energy", [0.0]) == (1.0, "J/m³")  # a zero is a value: J/m³
    values, _, unit = scaled("E_x", [1.2e11, None, float("nan")])
    assert values == [pytest.approx(120.0), None, None] and unit == "GPa"


def test_differing_fields_lists_each_jobs_value() -> None:
    a = {"name": "a", "interface": {"strength": 5e8, "young_modulus": 4e10}, "friction": 0.5}
    b = {"name": "b", "interface": {"strength": 6e8, "young_modulus": 4e10}, "friction": 0.5}
    assert differing_fields([a, b]) == {"interface.strength": [5e8, 6e8]}  # the name is not a difference


def test_changing_rate_gives_no_eta() -> None:
    est = Estimator(capped(1e-2))
    t, e = 0.0, 0.0
    for i in range(30):  # the rate doubles every 4 s: never steady
        t += 1.0
        e += 1e-5 * 2 ** (i / 4)
        out = est.update({"direction": "axial", "strain": e, "stress": 1.0}, t)
    assert out["eta_s"] is None and out["eta_unknown"] == UNKNOWN_CHANGING


@pytest.mark.parametrize("name", ["trace_alumina_2000_capped.jsonl", "trace_alumina_2000_capped_2.jsonl"])
def test_eta_on_recorded_traces(name: str) -> None:
    """Two runs of the browser test's job (alumina preset, φ 0.75, 2,000 particles, axial to a 0.08 %
    cap, the explicit route, tolerance 1e-8), recorded on 2 cores: 15 reports over 15 s, the strain
    rate growing nine-fold in steps. Every ETA given is within 0.5-2x of the loading's true remaining
    time (to its last report, at the cap): here none is given, the rate never holds 8 s (each
    report says why instead); the looser rules before gave 2.4x (contract.progress, RATE_SPAN_S)."""
    rows = replay(read_trace(DATA / name), capped(0.0008))
    t_end = rows[-1]["t"]
    shown = [r for r in rows if r["eta_s"] is not None and r["t"] < t_end]
    assert all(0.5 <= r["eta_s"] / (t_end - r["t"]) <= 2.0 for r in shown)
    assert all(r["eta_unknown"] in (UNKNOWN_MEASURING, UNKNOWN_CHANGING) for r in rows if r["eta_s"] is None)
    assert rows[-1]["strain"] == pytest.approx(0.0008)


def test_steady_rate_gets_an_eta_within_a_factor_of_two() -> None:
    """A rate that holds after a start-up ramp: the ETA appears once four 2 s spans agree."""
    est = Estimator(capped(1e-3))
    t, e, shown = 0.0, 0.0, []
    while e < 1e-3:
        t += 1.0
        e = min(e + (1e-5 if t > 5 else 2e-6 * t), 1e-3)
        out = est.update({"direction": "axial", "strain": e, "stress": 1.0}, t)
        if out["eta_s"] is not None:
            shown.append((t, out["eta_s"]))
    assert shown and shown[0][0] <= 5 + 2 * 4 + 1  # within a span of the rate holding for four spans
    assert all(0.5 <= eta / (t - at) <= 2.0 for at, eta in shown if at < t)
