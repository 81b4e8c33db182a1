"""The SVG plots of docs/validation.md (docs/validation_elastic.svg, docs/validation_fracture.svg),
hand-written through `engine.svg_panel.panel` (no plotting library)."""

from __future__ import annotations

from typing import Any

import numpy as np
from validation_specs import NU, PLATEAU
from validation_tables import fig15_set


def elastic_svg(rows: list[dict[str, Any]]) -> str:
    from engine import analytic as an
    from engine.svg_panel import panel

    cols = {0.5: "#1f77b4", 0.75: "#2ca02c", 0.9: "#d62728"}
    best: dict[tuple[float, float], dict[str, Any]] = {}
    for r in rows:  # the largest resolution of each (φ, ρ0)
        key = (r["phi"], r["rho0"])
        if key not in best or r["n"] > best[key]["n"]:
            best[key] = r
    rows = list(best.values())
    sx: list[dict[str, Any]] = []
    sy: list[dict[str, Any]] = []
    r0 = list(np.linspace(0.3, 10.0, 60))
    for phi, col in cols.items():
        beta = an.beta_shear_lag(20.0, phi, 1.0, 0.1, NU)
        sx.append({"kind": "line", "x": r0, "y": [an.barthelat_ratio(beta, x / 20.0, phi) for x in r0],
                   "color": col, "label": f"Eq 24 consistent, φ = {phi:g}"})
        pts = [r for r in rows if r["phi"] == phi]
        if pts:
            sx.append({"x": [r["rho0"] for r in pts], "y": [r["Ex"] for r in pts],
                       "err": [r["Ex_sd"] for r in pts], "color": col,
                       "label": f"DEM, φ = {phi:g} (n = {max(r['n'] for r in pts)})"})
    ph = list(np.linspace(0.3, 0.97, 60))
    sy.append({"kind": "line", "x": ph, "y": [an.bertoldi_ratio(p, 1.0, 0.1, NU) for p in ph], "color": "#1f77b4",
               "label": "Eq 27 corrected (= laminate)"})
    sy.append({"kind": "line", "x": ph, "y": [an.bertoldi_ratio_printed(p, 1.0, 0.1, NU) for p in ph],
               "color": "#888", "dash": True, "label": "Eq 27 as printed"})
    sy.append({"x": [r["phi"] for r in rows], "y": [r["Ey"] for r in rows], "err": [r["Ey_sd"] for r in rows],
               "color": "#d62728", "label": "DEM (all ρ0; largest n)"})
    ymax = max([1.0] + [r["Ex"] * 1.1 for r in rows])
    pa = panel(70, 40, 420, 300, (0.0, 10.0), (0.0, ymax), "(a) E_x/E_t, ρ = 20, E_i/E_t = 0.1", "ρ0 = kρ",
                "E_x/E_t", sx)
    pb = panel(590, 40, 420, 300, (0.3, 0.97), (0.0, 0.6), "(b) E_y/E_t, ρ = 20, E_i/E_t = 0.1", "φ",
                "E_y/E_t", sy)
    return ('<svg xmlns="http://www.w3.org/2000/svg" width="1060" height="390" font-family="sans-serif">\n'
            '<rect width="1060" height="390" fill="white"/>\n' + pa + "\n" + pb + "\n</svg>\n")


def fracture_svg(rows: list[dict[str, Any]], init_rows: list[dict[str, Any]] | None = None) -> str:
    """Left: Σ_init of the sequential-linear route (seed means, filled) and of the explicit runs at
    Σ_t/E_t = 2e-4 (hollow) against consistent Eq 30, Σ_max of the explicit runs; right: Fig. 15."""
    from engine.svg_panel import panel

    cols = {1e-3: "#1f77b4", 0.1: "#2ca02c", 1.0: "#d62728"}
    rs = [r for r in rows if r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9 and abs(r["som"] - 2e-4) < 1e-12]
    n_plot = max((r["n_req"] for r in rs), default=0)  # the finest resolution run (the issue's: 20,000)
    rs = [r for r in rs if r["n_req"] == n_plot]
    from engine import analytic as an

    series: list[dict[str, Any]] = []
    r0 = list(np.linspace(0.2, 5.5, 60))
    for ei, col in cols.items():
        beta = an.beta_shear_lag(10.0, 0.87, 1.0, ei, NU)
        series.append({"kind": "line", "x": r0, "y": [an.init_shear_lag_ratio(beta, 10.0, x / 10.0, 0.87, 1 / 6)
                                                    for x in r0], "color": col,
                       "label": f"Eq 30 consistent, E_i/E_t = {ei:g}"})
        pts = sorted([r for r in rs if abs(r["Ei"] - ei) < 1e-12 and r["init"] is not None],
                     key=lambda r: r["rho0"])
        if pts:
            series.append({"x": [r["rho0"] for r in pts], "y": [r["init"] for r in pts], "color": col,
                           "symbol": "circle-open", "label": f"explicit Σ_init (KE 1e-6), E_i/E_t = {ei:g}"})
        sl = [r for r in (init_rows or []) if abs(r["Ei"] - ei) < 1e-12 and r["init"] is not None
              and r["n_req"] == n_plot]
        if sl:
            xs = sorted({r["rho0"] for r in sl})
            series.append({"x": xs, "y": [float(np.mean([r["init"] for r in sl if r["rho0"] == x])) for x in xs],
                           "color": col, "symbol": "square", "label": f"sequential-linear Σ_init, E_i/E_t = {ei:g}"})
    series.append({"kind": "line", "x": [0.2, 5.5], "y": [PLATEAU, PLATEAU], "color": "#888", "dash": True,
                   "label": "paper plateau 0.4 Σ_t"})
    paper = [r for r in rows if r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9 and abs(r["som"] - 0.01325) < 1e-9
             and r["n_req"] == n_plot]
    peak_rows, peak_label = (paper, "explicit Σ_max at Σ_t/E_t = 0.013 (E_i/E_t = 0.1, 1)") if paper else (
        rs, "explicit Σ_max (all E_i)")
    if peak_rows:
        series.append({"x": [r["rho0"] for r in peak_rows], "y": [r["max"] for r in peak_rows], "color": "#9467bd",
                       "symbol": "star", "label": peak_label})
    pa = panel(70, 40, 480, 320, (0.0, 5.5), (0.0, 0.6), f"Σ/Σ_t, ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6, n = {n_plot}", "ρ0",
                "Σ/Σ_t", series)
    pb = _fig15_panel(660, 40, *fig15_set(rows), "ε_yy = ε_zz = 0")
    pc = _fig15_panel(660, 430, *fig15_set(rows, "free"), "plane strain, Σ_yy = 0")
    pd = _fig15_panel(70, 430, *fig15_set(rows, "free_3d"), "Σ_yy = Σ_zz = 0 (free_3d)")
    h = 800 if (pc or pd) else 410
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="1200" height="{h}" font-family="sans-serif">\n'
            f'<rect width="1200" height="{h}" fill="white"/>\n' + pa + "\n" + pb + "\n" + pc + "\n" + pd
            + "\n</svg>\n")


def _fig15_panel(x0: float, y0: float, al: list[dict[str, Any]], group: tuple[float, float, int], boundary: str) -> str:
    """Σ_max (per seed, coloured by regime; mean line) and mean W (scaled) against Σ_i/Σ_t (log)."""
    from engine.svg_panel import panel

    som, damp, n_req = group
    if len({r["Si"] for r in al}) < 3:  # a sweep needs a few Σ_i
        return ""
    sig = sorted({r["Si"] for r in al})
    mean_max = [float(np.mean([r["max"] for r in al if r["Si"] == v])) for v in sig]
    mean_w = [float(np.mean([r["W"] for r in al if r["Si"] == v])) for v in sig]
    regc = {1: "#1f77b4", 2: "#2ca02c", 3: "#d62728"}
    s2 = [{"kind": "line", "x": sig, "y": mean_max, "color": "#444", "label": "Σ_max/Σ_t (mean of seeds)"}]
    for g in (1, 2, 3):
        pts = [r for r in al if r["regime"] == g]
        if pts:
            s2.append({"x": [r["Si"] for r in pts], "y": [r["max"] for r in pts], "color": regc[g],
                       "label": f"regime {g}"})
    wmax = max(mean_w) or 1.0
    s2.append({"kind": "line", "x": sig, "y": [0.6 * w / wmax for w in mean_w], "color": "#ff7f0e",
               "dash": True, "label": f"W mean (scaled: 0.6 = {wmax:.3g} Σ_t²/E_t)"})
    return panel(x0, y0, 480, 320, (min(sig) * 0.8, max(sig) * 1.25), (0.0, 0.6),
                  f"Alumina (Fig. 15), {boundary}, n = {n_req}, Σ_t/E_t = {som:.3g}, damping {damp:g}",
                  "Σ_i/Σ_t (log)", "Σ_max/Σ_t", s2, logx=True)
