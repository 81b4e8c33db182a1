// What the study page plots: the summary values offered on its y axis, the labels of swept
// parameters in display units, and the regime map drawn from the aggregate when the API has none.

import { FIELD_BY_PATH, fmtNum } from "../fields.js";

// Summary values offered on the study page first (others found in the summaries follow).
export const Y_CHOICES = [
  ["sigma_max", "Strength Σ_max"], ["sigma_init", "Initiation stress Σ_init"], ["E_x", "Axial modulus E_x"],
  ["E_y", "Transverse modulus E_y"], ["dissipated_energy", "Dissipated energy"], ["strain_at_max", "Strain at Σ_max"],
  ["broken_bonds.interface", "Broken interface bonds"], ["broken_bonds.tablet", "Broken tablet bonds"],
  ["broken_bonds.mixed", "Broken mixed bonds"], ["E", "Young's modulus E (bulk)"], ["nu", "Poisson's ratio ν (bulk)"],
];
export const Y_SKIP = /^(timings|calibration|analytic)\.|^(steps|wall_time_s|particles|bonds|regime)$/;

export function numericKeys(obj, prefix = "", out = new Set()) {
  for (const [k, v] of Object.entries(obj || {})) {
    const key = prefix + k;
    if (typeof v === "number") out.add(key);
    else if (v && typeof v === "object" && !Array.isArray(v)) numericKeys(v, `${key}.`, out);
  }
  return out;
}

export function paramLabel(path) {
  const f = FIELD_BY_PATH[path];
  return f ? `${f.label}${f.unit ? " [" + f.unit + "]" : ""}` : path;
}

export function paramValue(path, v) {
  const f = FIELD_BY_PATH[path];
  return typeof v === "number" && f ? `${fmtNum(v / (f.scale || 1), 4)}${f.unit ? " " + f.unit : ""}` : String(v);
}

const REGIME_COLORS = { 1: "#1f77b4", 2: "#ff7f0e", 3: "#2ca02c" }; // as backend/plots.py

/** The regime over two swept parameters, from the study's aggregate (used when the API has no such plot). */
export function regimeMapFigure(study, [px, py]) {
  const byRegime = {};
  for (const pt of study.aggregate || []) {
    if (!pt.n_succeeded) continue;
    const r = pt.regime ?? "none";
    (byRegime[r] = byRegime[r] || []).push(pt);
  }
  const fx = FIELD_BY_PATH[px];
  const fy = FIELD_BY_PATH[py];
  const sx = fx?.scale || 1;
  const sy = fy?.scale || 1;
  const data = Object.entries(byRegime).map(([r, pts]) => ({
    type: "scatter", mode: "markers+text", name: r === "none" ? "no regime" : `regime ${r}`,
    x: pts.map((p) => p.params[px] / sx), y: pts.map((p) => p.params[py] / sy),
    text: pts.map(() => (r === "none" ? "–" : String(r))), textfont: { color: "#fff" },
    marker: { size: 26, symbol: "square", color: REGIME_COLORS[r] || "#7f7f7f" },
    hovertemplate: `${fx?.sym || px} %{x}<br>${fy?.sym || py} %{y}<br>${r === "none" ? "no regime" : "regime " + r}<extra></extra>`,
  }));
  const logx = (study.sweep[px] || []).every((v) => v > 0) && Math.max(...study.sweep[px]) / Math.min(...study.sweep[px]) > 50;
  const logy = (study.sweep[py] || []).every((v) => v > 0) && Math.max(...study.sweep[py]) / Math.min(...study.sweep[py]) > 50;
  return { data, layout: { title: { text: "Failure regime (most frequent over seeds)" }, template: "plotly_white",
    xaxis: { title: { text: paramLabel(px) }, type: logx ? "log" : "linear" },
    yaxis: { title: { text: paramLabel(py) }, type: logy ? "log" : "linear" }, margin: { t: 50, r: 20 } } };
}
