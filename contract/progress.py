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
last seconds (`RATE_SPAN_S`), and an ETA only where there is a basis for one:

- `loading.max_strain` set: every direction ends at that strain at the latest, so the remaining
  strain (this direction's and the next ones' whole caps) over the measured strain rate is the ETA
  (`eta_basis` says so), while that rate is steady (the last seconds' rate agrees with the rate of
  the seconds before: `STEADY_REL`); else `eta_unknown` says the rate is changing. It is an upper
  bound where failure completes before the cap.
- loading to failure (`max_strain` null): the end comes when the stress has fallen below a fraction
  of a peak that is not known in advance; no rate gives that time, so `eta_s` is null and
  `eta_unknown` says why. The engine's own fraction for such a run (`fraction`) is a guess.

The fraction done by strain (`strain_fraction`, capped runs only) is the one the dashboard draws.
"""

from __future__ import annotations

import json
import math
import os
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: The strain rate is measured over spans of RATE_SPAN_S seconds of this direction's reports (one
#: report a second: two or three reports a span), the newest STEADY_SPANS spans compared: the
#: explicit route's strain step adapts (it grows while the kinetic energy stays low, shrinks after
#: breaks), so a rate is extrapolated only while it holds: every span's rate within STEADY_REL of
#: the newest. Two recorded runs of the browser test's job (tests/service/data/trace_*: 15 s of
#: loading to a strain cap) show why it must be strict: the rate grows nine-fold in steps, with
#: plateaus of 4-6 s between them; the mean rate of the last 30 s gave ETAs 1.6-2.5x too long, three
#: agreeing 2 s spans 2.4x on a plateau. With four spans (8 s) within 10 % neither run gets an ETA:
#: the page says "unknown: the strain rate is still changing", which is true.
RATE_SPAN_S = 2.0
STEADY_SPANS = 4
STEADY_REL = 0.10
#: No ETA before this fraction of the first direction's cap: the first strain steps are the
#: kernel's start-up (the adaptive step grows from its initial value).
MIN_ETA_FRACTION = 0.1
#: The trace stops growing past this many lines (a run of days at one report a second stays below).
MAX_TRACE_LINES = 500_000

UNKNOWN_TO_FAILURE = "loading to failure: the end is not known in advance"
UNKNOWN_MEASURING = "measuring the strain rate"
UNKNOWN_CHANGING = "the strain rate is still changing"
UNKNOWN_STARTING = "building the sample"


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
        self.window: deque[tuple[float, float]] = deque()
        self.peak: float | None = None

    def _rate_between(self, i: int, j: int) -> float | None:
        (t0, e0), (t1, e1) = self.window[i], self.window[j]
        return (e1 - e0) / (t1 - t0) if t1 > t0 and e1 > e0 else None

    def _back(self, j: int) -> int | None:
        """The latest report at least RATE_SPAN_S before report j, or None."""
        t = self.window[j][0]
        for i in range(j - 1, -1, -1):
            if t - self.window[i][0] >= RATE_SPAN_S:
                return i
        return None

    def rates(self) -> list[float | None]:
        """The rates [1/s] of the newest STEADY_SPANS spans of RATE_SPAN_S, newest first (fewer
        while the direction is young; None for a span whose strain did not grow)."""
        out: list[float | None] = []
        j = len(self.window) - 1
        while len(out) < STEADY_SPANS and j > 0:
            i = self._back(j)
            if i is None:
                break
            out.append(self._rate_between(i, j))
            j = i
        return out

    def update(self, report: Mapping[str, Any], t: float) -> dict[str, Any]:
        """The estimate fields for the progress hash after `report` at Unix time `t`."""
        d, strain, stress = report.get("direction"), _num(report.get("strain")), _num(report.get("stress"))
        n = len(self.directions)
        if not d or strain is None:
            return {"eta_s": None, "eta_basis": None, "eta_unknown": UNKNOWN_STARTING, "directions": n,
                    "strain_fraction": 0.0 if self.cap is not None else None}
        if d != self.direction:
            self.direction, self.peak = d, None
            self.window.clear()
        self.window.append((t, strain))
        while len(self.window) > 2 and t - self.window[1][0] >= (STEADY_SPANS + 2) * RATE_SPAN_S:
            self.window.popleft()
        if stress is not None:
            self.peak = stress if self.peak is None else max(self.peak, stress)
        k = self.directions.index(d) if d in self.directions else 0
        spans = self.rates()
        rate = spans[0] if spans else None
        out: dict[str, Any] = {"direction_index": k, "directions": n, "peak_stress": self.peak,
                               "strain_rate": rate, "eta_s": None, "eta_basis": None, "eta_unknown": None,
                               "strain_fraction": None}
        if self.cap is None:
            out["eta_unknown"] = UNKNOWN_TO_FAILURE
            return out
        done = min(max(strain / self.cap, 0.0), 1.0)
        out["strain_fraction"] = (k + done) / n
        if rate is None or len(spans) < STEADY_SPANS or (k == 0 and done < MIN_ETA_FRACTION):
            out["eta_unknown"] = UNKNOWN_MEASURING
            return out
        if any(r is None or abs(r / rate - 1.0) > STEADY_REL for r in spans):
            out["eta_unknown"] = UNKNOWN_CHANGING
            return out
        remaining = max(self.cap - strain, 0.0) + self.cap * (n - k - 1)
        out["eta_s"] = remaining / rate
        out["eta_basis"] = ("the strain cap at the steady strain rate of the last seconds"
                            " (earlier if failure completes first)")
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
