"""Finished jobs side by side (GET /api/v1/compare?ids=a,b): their stress-strain curves overlaid (one
figure, every loaded direction of every job), their key numbers in one table, and the spec fields
that differ between them."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go

from backend.results import DIRECTION_COLUMN, read_curves
from backend.units import scale_for, title

#: The table's rows: summary key, label (units in `backend.units`).
KEY_NUMBERS = ("E_x", "E_y", "sigma_init", "sigma_max", "strain_at_max", "dissipated_energy", "regime", "route")
MAX_JOBS = 12
MAX_POINTS = 4000  # per curve (every k-th point and the last): the overlay of 12 jobs stays light
DASH = {"axial": "solid", "transverse": "dot"}


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(d, Mapping):
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
    else:
        out[prefix[:-1]] = d
    return out


def differing_fields(specs: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """The dotted spec paths whose values are not all equal, with each job's value (name excluded)."""
    flats = [_flat({k: v for k, v in (s or {}).items() if k != "name"}) for s in specs]
    paths = sorted(set().union(*flats)) if flats else []
    return {p: [f.get(p) for f in flats] for p in paths
            if len({json.dumps(f.get(p), sort_keys=True) for f in flats}) > 1}


def _thin(a: np.ndarray) -> np.ndarray:
    if len(a) <= MAX_POINTS:
        return a
    step = -(-len(a) // MAX_POINTS)
    idx = np.unique(np.r_[np.arange(0, len(a), step), len(a) - 1])
    return a[idx]


def compare_figure(jobs: Sequence[tuple[str, Path]]) -> dict[str, Any]:
    """One stress-strain figure of (label, result file) pairs: a colour per job, a dash per direction."""
    curves = [(name, read_curves(path)) for name, path in jobs]
    loaded = []
    for _, cs in curves:
        for direction, c in cs.items():
            stress = np.asarray(c.get("stress", np.zeros((0, 6))), float)
            if stress.ndim == 2 and len(stress):
                loaded.append(stress[:, DIRECTION_COLUMN.get(direction, 0)])
    sf, su = scale_for("stress", [float(np.nanmax(np.abs(s))) for s in loaded if np.isfinite(s).any()])
    ef, eu = scale_for("strain")
    fig = go.Figure()
    palette = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
               "#7f7f7f", "#bcbd22", "#393b79", "#637939")
    for i, (name, cs) in enumerate(curves):
        for direction, c in cs.items():
            strain = np.asarray(c.get("strain", []), float)
            stress = np.asarray(c.get("stress", np.zeros((0, 6))), float)
            if stress.ndim != 2 or not len(stress):
                continue
            keep = _thin(np.arange(len(strain)))
            y = stress[keep, DIRECTION_COLUMN.get(direction, 0)] / sf
            fig.add_trace(go.Scatter(
                x=[float(v) for v in strain[keep] / ef], y=[float(v) if np.isfinite(v) else None for v in y],
                mode="lines", name=f"{name} · {direction}", legendgroup=str(i),
                line={"color": palette[i % len(palette)], "dash": DASH.get(direction, "dash")},
                hovertemplate=f"strain %{{x:.4g}} {eu}<br>stress %{{y:.4g}} {su}<extra>{name} · {direction}</extra>"))
    fig.update_layout(title="Stress–strain of the compared jobs", template="plotly_white",
                      uirevision="nacrelab-compare", margin={"t": 50, "r": 20},
                      xaxis={"title": {"text": title("strain", eu)}}, yaxis={"title": {"text": title("stress", su)}})
    return json.loads(fig.to_json())


def key_numbers(summary: Mapping[str, Any] | None) -> dict[str, Any]:
    s = summary or {}
    return {k: s.get(k) for k in KEY_NUMBERS}


def table_units(summaries: Sequence[Mapping[str, Any] | None]) -> dict[str, dict[str, Any]]:
    """Per key number: {scale, unit} shared by every job of the table (one prefix a row)."""
    out = {}
    for k in KEY_NUMBERS:
        if k in ("route", "regime"):
            out[k] = {"scale": 1.0, "unit": ""}
            continue
        factor, unit = scale_for(k, [(s or {}).get(k) for s in summaries])
        out[k] = {"scale": factor, "unit": unit}
    return out
