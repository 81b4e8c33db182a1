"""The curve so far of a running job, from its trace (`contract.progress`): every direction from the
first progress report on, drawn as plotly figures (the page only draws them), with Σ_init and the
peak so far marked. Units as every other plot (`backend.units`)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import plotly.graph_objects as go

from backend.units import scale_for, title

#: At most this many points a direction go to the page (every k-th, the last one always): a run of
#: hours at one report a second stays a light figure.
MAX_POINTS = 2000
UIREVISION = "nacrelab-live"  # fixed: a user's zoom survives the updates


def _thin(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    if len(points) <= MAX_POINTS:
        return points
    step = -(-len(points) // MAX_POINTS)
    out = points[::step]
    return out if out[-1] is points[-1] else [*out, points[-1]]


def live_figures(trace: Mapping[str, list[dict[str, Any]]], init_broken_bonds: int = 50) -> dict[str, Any]:
    """{"stress_strain": figure, "broken_bonds": figure} (plotly JSON as dicts) of the trace."""
    stresses = [p["s"] for pts in trace.values() for p in pts if p.get("s") is not None]
    sf, su = scale_for("stress", stresses)
    ef, eu = scale_for("strain")
    ss, bb = go.Figure(), go.Figure()
    hover = f"strain %{{x:.4g}} {eu}<br>stress %{{y:.4g}} {su}<extra>%{{fullData.name}}</extra>"
    for direction, pts in trace.items():
        pts = _thin(pts)
        x = [p["e"] / ef for p in pts]
        comp = "xx" if direction == "axial" else "yy"
        ss.add_trace(go.Scatter(x=x, y=[None if p.get("s") is None else p["s"] / sf for p in pts],
                                mode="lines+markers", marker={"size": 4}, name=f"{direction} (σ_{comp}, live)",
                                hovertemplate=hover))
        bb.add_trace(go.Scatter(x=x, y=[p.get("b") for p in pts], mode="lines", name=f"{direction} (live)",
                                hovertemplate=f"strain %{{x:.4g}} {eu}<br>%{{y}} broken bonds<extra></extra>"))
        with_stress = [p for p in pts if p.get("s") is not None]
        if with_stress:
            top = max(with_stress, key=lambda p: p["s"])
            ss.add_trace(go.Scatter(x=[top["e"] / ef], y=[top["s"] / sf], mode="markers",
                                    name=f"Σ_max so far ({direction})", marker={"symbol": "star", "size": 12},
                                    hovertemplate=hover))
        if direction == "axial":
            first = next((p for p in pts if isinstance(p.get("b"), int) and p["b"] >= init_broken_bonds
                          and p.get("s") is not None), None)
            if first is not None:
                ss.add_trace(go.Scatter(x=[first["e"] / ef], y=[first["s"] / sf], mode="markers", name="Σ_init",
                                        marker={"symbol": "circle-open", "size": 12}, hovertemplate=hover))
    common = {"template": "plotly_white", "uirevision": UIREVISION, "margin": {"t": 50, "r": 20}}
    ss.update_layout(title="Stress–strain so far (one point per progress report)",
                     xaxis={"title": {"text": title("strain", eu)}},
                     yaxis={"title": {"text": title("stress", su)}}, **common)
    bb.update_layout(title="Broken bonds so far (all phases)", xaxis={"title": {"text": title("strain", eu)}},
                     yaxis={"title": {"text": "broken bonds [count]"}}, **common)
    return {"stress_strain": json.loads(ss.to_json()), "broken_bonds": json.loads(bb.to_json())}
