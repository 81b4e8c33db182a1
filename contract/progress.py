"""What a running job is known to have done: its trace (every progress report, appended by the worker)
and an honest estimate of what is left.

Trace: `D/jobs/<id>/trace.jsonl`, one JSON object a line, appended by the worker at each progress
report (about one a second): `d` direction, `e` loaded strain [-], `s` loaded stress [Pa], `b` broken
bonds, `n` steps (or solves), `t` Unix time [s], `a` attempt. The API serves the curve so far from it
(`read_trace`), every direction from the first report on, whenever the page is opened. A resumed
attempt covers again the strains after its checkpoint: its points replace the earlier attempt's
points at the same or larger strain (a resumed run equals an uninterrupted one).

Estimate (`Estimator`, run by the worker on each report; its fields go to the progress hash): the
direction (k of n), strain, stress against its peak so far, broken bonds, the strain rate over the
last seconds (`RATE_SPAN_S`), and an ETA only where it was right within a factor of two (0.5-2x
the true remaining time, every report after 10 % of the run) on the recorded traces of the
benchmark cases (tests/service/data/progress_traces/, `bench/progress_traces.py`; docs/CONTRACTS-internal.md,
"Progress estimate"). The rule, each step with the reason the traces gave:

- `loading.max_strain` set, the last direction loading: the remaining strain to the cap over the
  strain rate of the last WINDOW_SHARE of this direction's reports (at least MIN_WINDOW_S), which is
  `eta_s` while all of these hold (else `eta_unknown` says which does not):
  - the stress is at least PAST_PEAK of its peak so far: past a peak the cell softens, its strain
    rate grows and failure may complete before the cap (a two-direction trace's transverse loading
    fails at 0.30 % of a 0.45 % cap: the time to the cap was 2.4-2.6x the true time);
  - the rate of the window's newer half is within STEADY_RATIO of its older half's (the route's
    strain rate falls ten-fold in the first breaks, 0.2-0.5x ETAs before this check);
  - the ETA reaches no further ahead than this direction has been measured (HORIZON): the rate
    drifts within a factor of two over a run, so a rate measured over t seconds says little of the
    t seconds after those;
  - it is at least MIN_ETA_S: below, the reports (one a second) cannot time it to a factor of two,
    and `eta_unknown` says it is finishing (true remaining under 2 x MIN_ETA_S on every trace).
- an earlier direction of several: the next directions' loading is not measured, and differs (a
  transverse loading of the same cap took half the axial's time, failing before its cap): no ETA.
- loading to failure (`max_strain` null): the end comes when the stress has fallen below a fraction
  of a peak that is not known in advance (or the crack arrests past it); no rate gives that time,
  so `eta_s` is null and `eta_unknown` says why (the numbers: docs/CONTRACTS-internal.md). The
  engine's own fraction for such a run (`fraction`) is a guess.

The fraction done by strain (`strain_fraction`, capped runs only) is the one the dashboard draws.
"""

from __future__ import annotations

import bisect
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: The strain rate shown (`strain_rate`): over the last RATE_SPAN_S seconds of this direction's
#: reports (one report a second: two or three reports).
RATE_SPAN_S = 2.0
#: The ETA's strain rate: over the last WINDOW_SHARE of the time this direction has been reported
#: (at least MIN_WINDOW_S): the recent rate, long enough to average the route's bursts (a break
#: cascade holds the strain for seconds, then it moves on). On the 2,000-particle traces 0.3 gave
#: ETAs 0.99-1.8x, 0.4 and 0.5 up to 2.1x (the rate grows towards the cap: an older rate is slower).
WINDOW_SHARE = 0.3
MIN_WINDOW_S = 4.0
#: the window's newer half's rate within this factor of its older half's (module docstring)
STEADY_RATIO = 1.5
#: the stress below this share of its peak so far: past the peak (module docstring)
PAST_PEAK = 0.9
#: no ETA further ahead than HORIZON x the time this direction has been reported (module docstring)
HORIZON = 1.0
#: below this ETA [s] the report says "finishing" instead (module docstring)
MIN_ETA_S = 5.0
#: a direction's reports kept for the window: every other one is dropped when there are more (a run
#: of days at one report a second), the first and the newest always kept
MAX_POINTS = 4096
#: The trace stops growing past this many lines (a run of days at one report a second stays below).
MAX_TRACE_LINES = 500_000

UNKNOWN_TO_FAILURE = "loading to failure: the end is not known in advance"
UNKNOWN_MEASURING = "measuring the strain rate"
UNKNOWN_CHANGING = "the strain rate is still changing"
UNKNOWN_STARTING = "building the sample"
UNKNOWN_NEXT = "the next direction's loading is not measured yet"
UNKNOWN_PAST_PEAK = "past the peak so far: failure may complete before the strain cap"
UNKNOWN_AHEAD = "further ahead than the loading measured so far"
UNKNOWN_FINISHING = f"finishing: under {MIN_ETA_S:g} s at the strain rate so far"


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) else None


def append_trace(path: Path, report: Mapping[str, Any], t: float, attempt: int) -> None:
    """Append one progress report to the trace (a line under the atomic-append size, so a reader
    sees whole lines or, at worst, one cut last line, which `read_trace` skips)."""
    strain = _num(report.get("strain"))
    if not report.get("direction") or strain is None:
        return
    line = json.dumps({"d": str(report["direction"]), "e": strain, "s": _num(report.get("stress")),
                       "b": report.get("broken_bonds"), "n": report.get("step"), "t": round(t, 3),
                       "a": int(attempt)}, allow_nan=False)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (line + "\n").encode())
    finally:
        os.close(fd)


def append_trace_lines(path: Path, lines: list[str]) -> int:
    """Append trace lines made by `append_trace` elsewhere (a remote worker's, sent through the API):
    each must be one JSON object with a direction `d` and a strain `e`; the others are dropped.
    Appended in one write; returns how many were kept."""
    kept = []
    for line in lines:
        try:
            p = json.loads(line)
        except (TypeError, ValueError):
            continue
        if isinstance(p, dict) and isinstance(p.get("d"), str) and _num(p.get("e")) is not None:
            kept.append(json.dumps(p, allow_nan=False) + "\n")
    if kept:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, "".join(kept).encode())
        finally:
            os.close(fd)
    return len(kept)


def read_trace(path: Path) -> dict[str, list[dict[str, Any]]]:
    """The trace by direction, in the order loaded: points {d, e, s, b, n, t, a} with strain not
    decreasing (a resumed attempt's points replace the earlier ones they cover again)."""
    out: dict[str, list[dict[str, Any]]] = {}
    try:
        with open(path, encoding="utf-8") as f:
            for i, line in enumerate(f):
                if i >= MAX_TRACE_LINES:
                    break
                try:
                    p = json.loads(line)
                except ValueError:  # a line cut by a crash mid-append, or one being written
                    continue
                if not isinstance(p, dict) or _num(p.get("e")) is None or not isinstance(p.get("d"), str):
                    continue
                pts = out.setdefault(p["d"], [])
                # a later attempt's point replaces the earlier attempt's at the same or a larger strain
                # (equal strains within one attempt stay: a break cascade at one imposed strain)
                while pts and (pts[-1]["e"] > p["e"] or pts[-1]["e"] == p["e"] and pts[-1].get("a") != p.get("a")):
                    pts.pop()
                pts.append(p)
    except FileNotFoundError:
        return {}
    return out


def trace_lines(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            return sum(1 for _ in f)
    except FileNotFoundError:
        return 0


class Estimator:
    """The honest progress of one run, updated at each report (module docstring)."""

    def __init__(self, spec: Mapping[str, Any]) -> None:
        loading = (spec or {}).get("loading") or {}
        self.directions = [str(d) for d in (loading.get("directions") or ["axial"])]
        self.cap = _num(loading.get("max_strain"))
        self.direction: str | None = None
        self.points: list[tuple[float, float]] = []  # this direction's reports: (t [s], strain [-])
        self.peak: float | None = None

    def _at(self, t: float) -> int | None:
        """The index of the latest point at or before time `t`, or None."""
        i = bisect.bisect_right(self.points, (t, math.inf)) - 1
        return i if i >= 0 else None

    def _rate_since(self, i: int | None, j: int) -> float | None:
        if i is None or i >= j:
            return None
        (t0, e0), (t1, e1) = self.points[i], self.points[j]
        return (e1 - e0) / (t1 - t0) if t1 > t0 else None

    def rate(self) -> float | None:
        """The strain rate [1/s] over the last RATE_SPAN_S (None while the direction is younger)."""
        j = len(self.points) - 1
        return self._rate_since(self._at(self.points[j][0] - RATE_SPAN_S), j) if j > 0 else None

    def eta(self, strain: float, stress: float | None, k: int) -> tuple[float | None, str | None]:
        """(eta_s, None) or (None, why) for the newest report of direction k (module docstring)."""
        if self.cap is None:
            return None, UNKNOWN_TO_FAILURE
        if k < len(self.directions) - 1:
            return None, UNKNOWN_NEXT
        if stress is not None and self.peak is not None and self.peak > 0 and stress < PAST_PEAK * self.peak:
            return None, UNKNOWN_PAST_PEAK
        j = len(self.points) - 1
        t, measured = self.points[j][0], self.points[j][0] - self.points[0][0]
        window = max(MIN_WINDOW_S, WINDOW_SHARE * measured)
        if measured < window:
            return None, UNKNOWN_MEASURING
        a, m = self._at(t - window), self._at(t - window / 2)
        older, newer, rate = self._rate_since(a, m), self._rate_since(m, j), self._rate_since(a, j)
        if older is None or newer is None or rate is None:
            return None, UNKNOWN_MEASURING
        if older <= 0 or newer <= 0 or not 1 / STEADY_RATIO <= newer / older <= STEADY_RATIO:
            return None, UNKNOWN_CHANGING
        eta = max(self.cap - strain, 0.0) / rate
        if eta > HORIZON * measured:
            return None, UNKNOWN_AHEAD
        if eta < MIN_ETA_S:
            return None, UNKNOWN_FINISHING
        return eta, None

    def update(self, report: Mapping[str, Any], t: float) -> dict[str, Any]:
        """The estimate fields for the progress hash after `report` at Unix time `t`."""
        d, strain, stress = report.get("direction"), _num(report.get("strain")), _num(report.get("stress"))
        n = len(self.directions)
        if not d or strain is None:
            return {"eta_s": None, "eta_basis": None, "eta_unknown": UNKNOWN_STARTING, "directions": n,
                    "strain_fraction": 0.0 if self.cap is not None else None}
        if d != self.direction:
            self.direction, self.peak = d, None
            self.points = []
        if self.points and t <= self.points[-1][0]:  # a clock step back or a repeated stamp: not a rate
            self.points.pop()
        self.points.append((t, strain))
        if len(self.points) > MAX_POINTS:
            self.points = self.points[:-1:2] + [self.points[-1]]
        if stress is not None:
            self.peak = stress if self.peak is None else max(self.peak, stress)
        k = self.directions.index(d) if d in self.directions else 0
        eta, why = self.eta(strain, stress, k)
        out: dict[str, Any] = {"direction_index": k, "directions": n, "peak_stress": self.peak,
                               "strain_rate": self.rate(), "eta_s": eta, "eta_unknown": why,
                               "eta_basis": None if eta is None else (
                                   "the strain cap at the strain rate of the last seconds (earlier if "
                                   "failure completes first)"),
                               "strain_fraction": None}
        if self.cap is not None:
            out["strain_fraction"] = (k + min(max(strain / self.cap, 0.0), 1.0)) / n
        return out


def replay(trace: Mapping[str, list[dict[str, Any]]], spec: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The estimate the worker published at each point of a recorded trace (directions in their
    order), each with `t` [Unix s]: to check ETAs against the time the run really took."""
    est = Estimator(spec)
    out = []
    for direction in est.directions:
        for p in trace.get(direction, []):
            report = {"direction": direction, "strain": p["e"], "stress": p.get("s"), "broken_bonds": p.get("b")}
            out.append({"t": p["t"], "strain": p["e"], **est.update(report, p["t"])})
    return out
