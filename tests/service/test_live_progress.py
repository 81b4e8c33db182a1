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
    MIN_ETA_S,
    UNKNOWN_AHEAD,
    UNKNOWN_CHANGING,
    UNKNOWN_FINISHING,
    UNKNOWN_MEASURING,
    UNKNOWN_NEXT,
    UNKNOWN_PAST_PEAK,
    UNKNOWN_TO_FAILURE,
    Estimator,
    append_trace,
    read_trace,
    replay,
)

TRACES = Path(__file__).parent / "data" / "progress_traces"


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
    """A steady 1e-5 strain a second to a 1e-3 cap, one report a second from t = 1 s: the ETA is the
    remaining strain over the rate, once it reaches no further ahead than the time reported (the
    HORIZON rule: at 40 s, 60 s ahead after 39 s reported) and until it is under MIN_ETA_S."""
    est = Estimator(capped(1e-3))
    seen = {}
    for t in range(1, 101):
        seen[t] = est.update({"direction": "axial", "strain": 1e-5 * t, "stress": 1e6 * t}, float(t))
    assert seen[1]["eta_s"] is None and seen[1]["eta_unknown"] == UNKNOWN_MEASURING  # one report: no rate
    assert seen[4]["eta_unknown"] == UNKNOWN_MEASURING  # 3 s reported: under the 4 s window
    assert seen[40]["eta_s"] is None and seen[40]["eta_unknown"] == UNKNOWN_AHEAD  # 60 s ahead after 39 s
    assert seen[60]["eta_s"] == pytest.approx(40.0) and seen[60]["eta_basis"]  # 4e-4 / 1e-5
    assert seen[60]["strain_fraction"] == pytest.approx(0.6)
    assert seen[60]["strain_rate"] == pytest.approx(1e-5)
    assert seen[96]["eta_s"] is None and seen[96]["eta_unknown"] == UNKNOWN_FINISHING  # 4 s < MIN_ETA_S
    assert seen[100]["eta_unknown"] == UNKNOWN_FINISHING  # at the cap: the result is being written


def test_an_earlier_direction_gets_no_eta_the_last_one_measures_its_own() -> None:
    est = Estimator(capped(1e-3, ("axial", "transverse")))
    for t in range(1, 80):
        out = est.update({"direction": "axial", "strain": 1e-5 * t, "stress": 1e6 * t}, float(t))
        assert out["eta_s"] is None and out["eta_unknown"] == UNKNOWN_NEXT
    assert out["strain_fraction"] == pytest.approx(0.79 / 2)
    # the next direction measures its own rate (twice the axial one) from its first report
    outs = [est.update({"direction": "transverse", "strain": 2e-5 * (t - 80), "stress": 1e6 * (t - 80)}, float(t))
            for t in range(81, 121)]
    assert outs[0]["direction_index"] == 1 and outs[0]["peak_stress"] == 1e6 and outs[0]["eta_s"] is None
    assert outs[0]["strain_fraction"] == pytest.approx((1 + 0.02) / 2)
    assert outs[29]["eta_s"] == pytest.approx(20.0)  # t = 110: 4e-4 left at 2e-5 a second, 29 s reported


def test_past_the_peak_gets_no_eta() -> None:
    """The stress below 0.9 of its peak so far: the cell softens, failure may come before the cap."""
    est = Estimator(capped(1e-2))
    for t in range(1, 61):
        stress = 1e8 * min(t, 40) - 5e7 * max(t - 40, 0)  # the peak at t = 40, then falling
        out = est.update({"direction": "axial", "strain": 1e-5 * t, "stress": stress}, float(t))
        if t == 40:
            assert out["eta_unknown"] != UNKNOWN_PAST_PEAK
    assert out["eta_s"] is None and out["eta_unknown"] == UNKNOWN_PAST_PEAK
    assert out["peak_stress"] == pytest.approx(4e9)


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


def load_trace(path: Path) -> tuple[dict, dict[str, list[dict]]]:
    """A recorded trace of bench/progress_traces.py: its record, and its reports as `read_trace` gives
    a job's (by direction, in the order loaded)."""
    rec = json.loads(path.read_text())
    by_direction: dict[str, list[dict]] = {}
    for t, d, e, stress, b, n, _ in rec["reports"]:
        by_direction.setdefault(d, []).append({"d": d, "e": e, "s": stress, "b": b, "n": n, "t": t})
    return rec, by_direction


TRACE_FILES = sorted(p.name for p in TRACES.glob("*.json"))


def test_the_recorded_traces_are_the_benchmark_cases_on_the_default_route() -> None:
    """The stored set (bench/progress_traces.py): the three time-to-solution cases to failure, runs
    capped before the peak, both directions, a moduli run; all of one engine code version, on the
    default route (no solver.mode given: "auto"; the moduli run names its own)."""
    records = {name: json.loads((TRACES / name).read_text()) for name in TRACE_FILES}
    assert {"nacre.json", "soft.json", "mid.json", "nacre_capped.json", "nacre_capped_n2000.json",
            "nacre_capped_2d.json", "nacre_moduli.json"} <= set(records), sorted(records)
    assert len({r["code_version"]["key"] for r in records.values()}) == 1
    assert all(r["code_version"]["commit"] and r["code_version"]["dirty"] is False for r in records.values())
    for name, r in records.items():
        assert r["spec"].get("solver", {}).get("mode", "auto") == ("moduli" if "moduli" in name else "auto"), name
        assert r["spec"]["discretization"]["particles"] == (2000 if "_n2000" in name else 600), name
        times = [row[0] for row in r["reports"]]
        assert times == sorted(times) and all(0 < t <= r["t_end"] for t in times), name
    to_failure = [r for n, r in records.items() if r["spec"]["loading"]["max_strain"] is None and "moduli" not in n]
    assert {r["route"] for r in to_failure} == {"explicit"} and len(to_failure) >= 3
    assert all(e == "max_strain" for e in records["nacre_capped_n2000.json"]["end_reason"].values())
    assert records["nacre_moduli.json"]["reports"] == []  # one static solve: nothing to report


@pytest.mark.parametrize("name", TRACE_FILES)
def test_eta_on_recorded_traces(name: str) -> None:
    """Every report of a recorded run replayed through the worker's estimator: wherever an ETA is
    given after 10 % of the run it is within 0.5-2x of the true remaining time (to the run's end,
    the return of engine.run: the issue's criterion); where it says "finishing" the run ended within
    2 x MIN_ETA_S; a run to failure never gets one, nor an earlier direction of two (the rule and
    its reasons: contract.progress). Measured ratios: docs/CONTRACTS-internal.md."""
    rec, trace = load_trace(TRACES / name)
    rows = replay(trace, rec["spec"])
    assert len(rows) == len(rec["reports"])
    t_end = rec["t_end"]
    ratios = [r["eta_s"] / (t_end - r["t"]) for r in rows if r["eta_s"] is not None and r["t"] >= 0.1 * t_end]
    assert all(0.5 <= q <= 2.0 for q in ratios), [round(q, 2) for q in ratios]
    assert all(t_end - r["t"] < 2 * MIN_ETA_S for r in rows if r["eta_unknown"] == UNKNOWN_FINISHING), name
    assert all(r["eta_unknown"] for r in rows if r["eta_s"] is None)
    if rec["spec"]["loading"]["max_strain"] is None:
        assert all(r["eta_unknown"] == UNKNOWN_TO_FAILURE for r in rows)
    last = rec["spec"]["loading"]["directions"][-1]
    assert all(r["eta_s"] is None for r, p in zip(rows, rec["reports"], strict=True) if p[1] != last)


@pytest.mark.parametrize(("name", "at_least"), [("nacre_capped_n2000.json", 5), ("nacre_capped_n2000_seed2.json", 9)])
def test_an_eta_is_given_on_the_capped_runs(name: str, at_least: int) -> None:
    """The runs capped before their peak (47 and 33 s at 2,000 particles) get an ETA on 5 and 9
    reports (counts of the deterministic replay, not a tolerance: fewer means a rule stricter than
    these traces need), each within the factor of two of test_eta_on_recorded_traces."""
    rec, trace = load_trace(TRACES / name)
    shown = [r for r in replay(trace, rec["spec"]) if r["eta_s"] is not None]
    assert len(shown) >= at_least, len(shown)
    assert all(r["t"] >= 0.1 * rec["t_end"] for r in shown)  # none in the first tenth, which is unchecked


def test_steady_rate_gets_an_eta_within_a_factor_of_two() -> None:
    """A rate that holds after a start-up ramp: the ETA appears once the window's halves agree and it
    reaches no further ahead than the time reported, and it stays within a factor of two."""
    est = Estimator(capped(1e-3))
    t, e, shown = 0.0, 0.0, []
    while e < 1e-3:
        t += 1.0
        e = min(e + (1e-5 if t > 5 else 2e-6 * t), 1e-3)
        out = est.update({"direction": "axial", "strain": e, "stress": 1.0}, t)
        if out["eta_s"] is not None:
            shown.append((t, out["eta_s"]))
    # the rest at 1e-5 a second meets the time reported (from t = 1) near t = 52
    assert shown and shown[0][0] <= 55, shown[:3]
    assert all(0.5 <= eta / (t - at) <= 2.0 for at, eta in shown if at < t)
