"""A study's points aggregated over `discretization.seed`: mean and sample standard deviation of every
numeric summary value, per combination of the other swept parameters."""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Mapping
from typing import Any

from backend.models import Study
from contract.states import ACTIVE, CANCELLED, FAILED, QUEUED, RUNNING, STATUSES, SUCCEEDED

SEED = "discretization.seed"


def flatten_numeric(summary: Mapping[str, Any] | None) -> dict[str, float]:
    """Numeric summary values by key; nested objects one level deep as `outer.inner`."""
    out: dict[str, float] = {}
    for k, v in (summary or {}).items():
        if isinstance(v, bool):
            continue
        if isinstance(v, int | float) and math.isfinite(v):
            out[k] = float(v)
        elif isinstance(v, Mapping):
            for k2, v2 in v.items():
                if isinstance(v2, int | float) and not isinstance(v2, bool) and math.isfinite(v2):
                    out[f"{k}.{k2}"] = float(v2)
    return out


def parameters(study: Study) -> list[str]:
    return [k for k in study.sweep if k != SEED]


def _key(v: Any) -> Any:
    return v if isinstance(v, str | int | float | bool | type(None)) else repr(v)


def aggregate(study: Study) -> list[dict[str, Any]]:
    params = parameters(study)
    groups: dict[tuple, list] = {}
    for point in study.points:
        key = tuple(_key(point.params.get(p)) for p in params)
        groups.setdefault(key, []).append(point)
    out = []
    for points in groups.values():
        done = [p for p in points if p.job.status == SUCCEEDED and p.job.summary]
        values: dict[str, list[float]] = {}
        regimes: list[int] = []
        for p in done:
            for k, v in flatten_numeric(p.job.summary).items():
                values.setdefault(k, []).append(v)
            if isinstance(p.job.summary.get("regime"), int):
                regimes.append(p.job.summary["regime"])
        mean = {k: statistics.fmean(v) for k, v in values.items()}
        std = {k: (statistics.stdev(v) if len(v) > 1 else 0.0) for k, v in values.items()}
        out.append({
            "params": {p: points[0].params.get(p) for p in params},
            "seeds": [p.params.get(SEED, p.job.spec.get("discretization", {}).get("seed")) for p in points],
            "job_ids": [p.job_id for p in points], "n": len(points), "n_succeeded": len(done),
            "mean": mean, "std": std,
            "regime": Counter(regimes).most_common(1)[0][0] if regimes else None,
        })
    return out


def status_counts(study: Study) -> dict[str, int]:
    counts = dict.fromkeys(STATUSES, 0)
    for p in study.points:
        counts[p.job.status] += 1
    return counts


def overall_status(counts: Mapping[str, int]) -> str:
    if counts.get(RUNNING):
        return RUNNING
    if any(counts.get(s) for s in ACTIVE):
        return QUEUED
    if counts.get(FAILED):
        return FAILED
    if counts.get(CANCELLED):
        return CANCELLED
    return SUCCEEDED
