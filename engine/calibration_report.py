"""The report of the measured calibration (docs/calibration.md): the comparison plot of the table
against Eqs 13-15 and the paper's Table 1 values (hand-written SVG, `engine.svg_panel`) and the
table as markdown. `python -m engine.calibration --svg PATH` and `--markdown` write them."""

from __future__ import annotations

from typing import Any

import numpy as np

from engine.svg_panel import panel

#: Paper values (Table 1, Eqs 16-17) at Z_b·D = 4.34, for comparison only.
PAPER_SIGMA_N_OVER_E = 3.33
PAPER_SIGMA_RC_OVER_STRENGTH = 2.12


def calibration_svg(data: dict[str, Any]) -> str:
    """Three panels comparing the measured table with Eqs 13-15 and the paper's Table 1 values."""
    from engine import analytic as an

    el, st = data["elastic"], data["strength"]
    alpha = np.asarray(el["alpha"])
    seeds = data["packing_stats"]
    zbd = [p["Z_b_D"] for p in seeds]
    k021 = int(np.argmin(np.abs(alpha - 0.21)))
    e_seed = [r["E_over_sigma_n"][k021] for r in el["per_seed"]]
    zx = list(np.linspace(3.0, 5.5, 26))
    runs = [r for r in st["runs"] if abs(r["alpha"] - 0.21) < 1e-9]
    z_of_seed = {p["seed"]: p["Z_b_D"] for p in seeds}
    a_line = list(np.exp(np.linspace(np.log(alpha.min()), np.log(alpha.max()), 60)))
    pa = panel(70, 40, 300, 240, (3.0, 5.5), (0.0, 0.9), "(a) E/σ_N at α = 0.21", "Z_b·D", "E/σ_N", [
        {"kind": "line", "x": zx, "y": [an.e_over_sigma_n(z, 0.21) for z in zx], "color": "#1f77b4",
         "label": "Eq 14"},
        {"x": zbd, "y": e_seed, "color": "#d62728", "label": "measured (k_n = 4σ_N R*)"},
        {"x": zbd, "y": [v / 2 for v in e_seed], "color": "#ff9896", "label": "measured / 2 (k_n = 2σ_N R*)"},
        {"x": [an.PAPER_ZB_D], "y": [1 / PAPER_SIGMA_N_OVER_E], "symbol": "star", "color": "#2ca02c",
         "label": "paper σ_N = 3.33 E"}] + ([
        {"x": data["zbd_scan"]["Z_b_D"], "y": data["zbd_scan"]["E_over_sigma_n"], "color": "#ff7f0e",
         "label": "re-bonded at κ = 1 to 1.15"},
        {"x": data["zbd_scan"]["Z_b_D"], "y": [v / 2 for v in data["zbd_scan"]["E_over_sigma_n"]],
         "color": "#ffbb78", "label": "re-bonded, / 2"}] if "zbd_scan" in data else []), legend_left=True)
    pb = panel(460, 40, 300, 240, (alpha.min(), alpha.max()), (-0.2, 0.35), "(b) ν against α = σ_T/σ_N",
                "α (log scale)", "ν", [
        {"kind": "line", "x": a_line, "y": [an.nu_from_alpha(a) for a in a_line], "color": "#1f77b4",
         "label": "Eq 13"},
        {"x": list(alpha), "y": el["nu"], "err": el["nu_std"], "color": "#d62728", "label": "measured"},
        {"x": [0.21], "y": [0.2], "symbol": "star", "color": "#2ca02c", "label": "paper α = 0.21, ν = 0.2"}],
                logx=True)
    pc = panel(850, 40, 300, 240, (3.0, 5.5), (0.2, 0.7), "(c) Σ/σ_Rc (tension, α = 0.21)", "Z_b·D",
                "Σ_max/σ_Rc", [
        {"kind": "line", "x": zx, "y": [an.strength_over_sigma_rc(z) for z in zx], "color": "#1f77b4",
         "label": "Eq 15"},
        {"x": [r.get("Z_b_D") or z_of_seed[r["seed"]] for r in runs], "y": [r["strength_over_sigma_rc"] for r in runs],
         "color": "#d62728", "label": "measured Σ_max"},
        {"x": zbd, "y": [r["first_break_over_sigma_rc"][k021] for r in el["per_seed"]], "color": "#9467bd",
         "label": "first bond break (linear)"},
        {"x": [an.PAPER_ZB_D], "y": [1 / PAPER_SIGMA_RC_OVER_STRENGTH], "symbol": "star", "color": "#2ca02c",
         "label": "paper σ_Rc = 2.12 Σ"}])
    return ('<svg xmlns="http://www.w3.org/2000/svg" width="1200" height="330" font-family="sans-serif">\n'
            '<rect width="1200" height="330" fill="white"/>\n' + pa + "\n" + pb + "\n" + pc + "\n</svg>\n")


def markdown_table(data: dict[str, Any]) -> str:
    """The measured table as markdown, with Eqs 13-14 at the packings' mean Z_b·D."""
    from engine import analytic as an

    el, st = data["elastic"], data["strength"]
    z = data["Z_b_D"]
    rows = ["| α = σ_T/σ_N | E/σ_N measured | E/σ_N Eq 14 | ν measured | ν Eq 13 | first break Σ/σ_Rc | "
            "Σ_max/σ_Rc measured |", "|---|---|---|---|---|---|---|"]
    s_map = dict(zip(st["alpha"], zip(st["strength_over_sigma_rc"], st["strength_over_sigma_rc_std"],
                                      strict=True), strict=True))
    for i, a in enumerate(el["alpha"]):
        s = s_map.get(a)
        rows.append(f"| {a:g} | {el['E_over_sigma_n'][i]:.4f} ± {el['E_over_sigma_n_std'][i]:.4f} | "
                    f"{an.e_over_sigma_n(z, a):.4f} | {el['nu'][i]:.4f} ± {el['nu_std'][i]:.4f} | "
                    f"{an.nu_from_alpha(a):.4f} | {el['first_break_over_sigma_rc'][i]:.3f} | "
                    + (f"{s[0]:.3f} ± {s[1]:.3f}" if s else "") + " |")
    return "\n".join(rows) + "\n"

