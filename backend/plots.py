"""Plotly figure JSON, built from the result HDF5 (jobs) or the registry (studies); the page draws it
with Plotly.react. Names are a fixed set: a request never names a file."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go

from backend.results import DIRECTION_COLUMN, read_curves, read_particles
from backend.units import label as quantity_label
from backend.units import scale_for, scaled
from backend.units import title as axis_title

JOB_PLOTS = ("stress_strain", "broken_bonds", "broken_bonds_map")
STUDY_PLOTS = ("sweep", "regime_map")
MAX_MAP_POINTS = 200_000
MPA = 1e6
PERCENT = 0.01  # strains are drawn in %
UIREVISION = "nacrelab"  # fixed, so a user's zoom survives live updates
REGIME_COLORS = {1: "#1f77b4", 2: "#ff7f0e", 3: "#2ca02c", None: "#7f7f7f"}
# Model values drawn beside a study's summary value (keys of engine.analytic.analytic_for_spec).
ANALYTIC_FOR = {
    "E_x": ("E_x_barthelat", "E_x_begley"),
    "E_y": ("E_y_bertoldi", "E_y_laminate"),
    "sigma_init": ("sigma_init_uniform", "sigma_init_shear_lag"),
    "E": ("E",),
    "nu": ("nu",),
}


def _list(a: Any, scale: float = 1.0) -> list[float | None]:
    arr = np.asarray(a, dtype=float).ravel() / scale
    return [float(v) if math.isfinite(v) else None for v in arr.tolist()]


def _layout(title: str, x: str, y: str, **kw: Any) -> dict[str, Any]:
    return dict(title=title, xaxis={"title": {"text": x}}, yaxis={"title": {"text": y}},
                uirevision=UIREVISION, template="plotly_white", **kw)


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) else None


def stress_strain(path: Path, summary: Mapping[str, Any] | None) -> go.Figure:
    """Loaded stress against strain, one line per direction; Σ_init and Σ_max marked on the axial one."""
    curves = read_curves(path)
    summary = summary or {}
    fig = go.Figure()
    for direction, c in curves.items():
        col = DIRECTION_COLUMN.get(direction, 0)
        strain = np.asarray(c.get("strain", []), float)
        stress = np.asarray(c.get("stress", np.zeros((0, 6))), float)
        y = stress[:, col] if stress.ndim == 2 and len(stress) else np.zeros(0)
        comp = "xx" if col == 0 else "yy"
        fig.add_trace(go.Scatter(x=_list(strain, PERCENT), y=_list(y, MPA), mode="lines",
                                 name=f"{direction} (σ_{comp})",
                                 hovertemplate="strain %{x:.4g} %<br>stress %{y:.4g} MPa<extra></extra>"))
    axial = curves.get("axial")
    if axial is not None:
        strain = np.asarray(axial.get("strain", []), float)
        s_init, s_max, e_max = (_num(summary.get(k)) for k in ("sigma_init", "sigma_max", "strain_at_max"))
        if s_init is not None and len(strain):
            broken = sum(np.asarray(axial[k], float) for k in ("broken_interface", "broken_tablet",
                                                               "broken_mixed") if k in axial)
            threshold = int((summary.get("calibration") or {}).get("init_broken_bonds", 50)) \
                if isinstance(summary.get("calibration"), dict) else 50
            idx = np.nonzero(np.asarray(broken) >= threshold)[0] if np.ndim(broken) else []
            x = float(strain[idx[0]]) if len(idx) else None
            if x is not None:
                fig.add_trace(go.Scatter(x=[x / PERCENT], y=[s_init / MPA], mode="markers+text", name="Σ_init",
                                         text=["Σ_init"], textposition="top left",
                                         marker={"symbol": "circle-open", "size": 12}))
        if s_max is not None and e_max is not None:
            fig.add_trace(go.Scatter(x=[e_max / PERCENT], y=[s_max / MPA], mode="markers+text", name="Σ_max",
                                     text=["Σ_max"], textposition="top right",
                                     marker={"symbol": "star", "size": 12}))
    fig.update_layout(**_layout("Stress-strain", "strain [%]", "stress [MPa]"))
    return fig


def broken_bonds(path: Path) -> go.Figure:
    """Cumulative broken bonds against strain, by bond phase, per direction."""
    curves = read_curves(path)
    fig = go.Figure()
    dash = {"axial": "solid", "transverse": "dot"}
    for direction, c in curves.items():
        strain = c.get("strain", [])
        for key, label in (("broken_interface", "interface"), ("broken_tablet", "tablet"),
                           ("broken_mixed", "mixed")):
            if key in c:
                fig.add_trace(go.Scatter(x=_list(strain, PERCENT), y=_list(c[key]), mode="lines",
                                         name=f"{label} ({direction})",
                                         line={"dash": dash.get(direction, "dash")}))
    fig.update_layout(**_layout("Broken bonds", "strain [%]", "broken bonds [count]"))
    return fig


def broken_bonds_map(path: Path) -> go.Figure:
    """Broken bonds per particle on the x-y plane (the view of Fig. 14)."""
    p = read_particles(path)
    pos = np.asarray(p.get("position", np.zeros((0, 3))), float)
    count = np.asarray(p.get("broken_bonds", np.zeros(len(pos))), float)
    if len(pos) > MAX_MAP_POINTS:  # keep the JSON light: every k-th particle, and every damaged one
        keep = np.zeros(len(pos), bool)
        keep[:: math.ceil(len(pos) / MAX_MAP_POINTS)] = True
        keep |= count > 0
        pos, count = pos[keep], count[keep]
    order = np.argsort(count, kind="stable")  # damaged particles drawn on top
    pos, count = pos[order], count[order]
    um = 1e-6
    fig = go.Figure(go.Scattergl(
        x=_list(pos[:, 0] if len(pos) else [], um), y=_list(pos[:, 1] if len(pos) else [], um),
        mode="markers", name="particles",
        marker={"color": _list(count), "colorscale": "Viridis", "size": 4, "showscale": True,
                "colorbar": {"title": {"text": "broken bonds"}}},
        hovertemplate="x %{x:.3g} µm<br>y %{y:.3g} µm<br>broken bonds %{marker.color}<extra></extra>"))
    fig.update_layout(**_layout("Broken bonds per particle", "x [µm]", "y [µm]"))
    fig.update_yaxes(scaleanchor="x", scaleratio=1)
    return fig


def job_figure(name: str, path: Path, summary: Mapping[str, Any] | None) -> str:
    if name == "stress_strain":
        fig = stress_strain(path, summary)
    elif name == "broken_bonds":
        fig = broken_bonds(path)
    elif name == "broken_bonds_map":
        fig = broken_bonds_map(path)
    else:  # the route only passes names of JOB_PLOTS
        raise ValueError(name)
    return fig.to_json()


def sweep_figure(aggregate: Sequence[Mapping[str, Any]], x: str, y: str, others: Sequence[str],
                 analytic: Callable[[Mapping[str, Any]], Mapping[str, Any] | None] | None) -> str:
    """A summary value `y` against the swept parameter `x`: mean ± std over seeds, one trace per
    regime (points coloured by failure regime), and the analytic model values beside them. Other
    swept parameters (`others`) split the points into separate series. Both axes, the hover and the
    legend in the units of `backend.units` (GPa, MPa, %, MJ/m³: the prefix the data need)."""
    fig = go.Figure()
    xs = [pt["params"].get(x) for pt in aggregate]
    ys = [pt["mean"].get(y) for pt in aggregate]
    xf, xu = scale_for(x, xs)
    yf, yu = scale_for(y, ys)
    xname, yname = quantity_label(x), quantity_label(y)

    def sx(v: Any) -> Any:
        return v / xf if isinstance(v, int | float) and not isinstance(v, bool) else v

    def other_text(o: str, v: Any) -> str:
        f, u = scale_for(o, [pt["params"].get(o) for pt in aggregate])
        return f"{quantity_label(o)} = {v / f:.4g} {u}" if isinstance(v, int | float) else f"{quantity_label(o)} = {v}"

    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for point in aggregate:
        key = tuple((o, _hashable(point["params"].get(o))) for o in others)
        groups.setdefault(key, []).append(point)
    for key, points in groups.items():
        label = ", ".join(other_text(o, v) for o, v in key)
        by_regime: dict[Any, list[Mapping[str, Any]]] = {}
        for pt in points:
            if pt["mean"].get(y) is not None:
                by_regime.setdefault(pt.get("regime"), []).append(pt)
        for regime, pts in sorted(by_regime.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)):
            name = f"regime {regime}" if regime is not None else "no regime"
            fig.add_trace(go.Scatter(
                x=[sx(pt["params"].get(x)) for pt in pts], y=[pt["mean"][y] / yf for pt in pts],
                error_y={"type": "data", "array": [pt["std"].get(y, 0.0) / yf for pt in pts], "visible": True},
                mode="markers", name=f"{name}{' · ' + label if label else ''}",
                marker={"color": REGIME_COLORS.get(regime, "#7f7f7f"), "size": 9},
                customdata=[[pt["n_succeeded"]] for pt in pts],
                hovertemplate=f"{xname} %{{x:.4g}} {xu}<br>{yname} %{{y:.4g}} ± %{{error_y.array:.2g}} {yu}"
                              "<br>seeds %{customdata[0]}<extra></extra>"))
        if analytic is not None:
            ordered = sorted(points, key=lambda pt: _sort_key(pt["params"].get(x)))
            models: dict[str, list[tuple[Any, float | None]]] = {}
            for pt in ordered:
                values = analytic(pt["params"]) or {}
                for m in ANALYTIC_FOR.get(y, ()):
                    models.setdefault(m, []).append((pt["params"].get(x), _num(values.get(m))))
            for m, xy in models.items():
                if any(v is not None for _, v in xy):
                    fig.add_trace(go.Scatter(x=[sx(a) for a, _ in xy], y=[None if b is None else b / yf for _, b in xy],
                                             mode="lines", name=f"{m} (analytic){' · ' + label if label else ''}",
                                             line={"dash": "dash"},
                                             hovertemplate=f"{xname} %{{x:.4g}} {xu}<br>{m} %{{y:.4g}} {yu}"
                                                           "<extra></extra>"))
    fig.update_layout(**_layout(f"{y}: {yname} against {xname}", axis_title(x, xu), axis_title(y, yu)))
    return fig.to_json()


def _hashable(v: Any) -> Any:
    return v if isinstance(v, str | int | float | bool | type(None)) else str(v)


def _sort_key(v: Any) -> tuple:
    return (0, v, "") if isinstance(v, int | float) and not isinstance(v, bool) else (1, 0, str(v))


def regime_map_figure(aggregate: Sequence[Mapping[str, Any]], x: str, y: str | None) -> str:
    """The failure regime of each swept point: `x` against a second swept parameter `y` (or the
    regime itself when only one parameter is swept), one colour per regime; axes in display units."""
    fig = go.Figure()
    xs, xf, xu = scaled(x, [pt["params"].get(x) for pt in aggregate])
    ys, yf, yu = scaled(y, [pt["params"].get(y) for pt in aggregate]) if y else ([], 1.0, "")
    by_regime: dict[Any, list[int]] = {}
    for i, pt in enumerate(aggregate):
        by_regime.setdefault(pt.get("regime"), []).append(i)
    for regime, idx in sorted(by_regime.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)):
        fig.add_trace(go.Scatter(
            x=[xs[i] for i in idx], y=[ys[i] for i in idx] if y else [regime for _ in idx],
            mode="markers", name=f"regime {regime}" if regime is not None else "no result yet",
            marker={"color": REGIME_COLORS.get(regime, "#7f7f7f"), "size": 14, "symbol": "square"},
            hovertemplate=f"{quantity_label(x)} %{{x:.4g}} {xu}<br>"
                          + (f"{quantity_label(y)} %{{y:.4g}} {yu}" if y else "regime %{y}") + "<extra></extra>"))
    fig.update_layout(**_layout("Failure regime", axis_title(x, xu), axis_title(y, yu) if y else "regime"))
    return fig.to_json()
