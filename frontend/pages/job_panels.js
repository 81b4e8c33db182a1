// The result panels of the job page: the summary (with the regime in words), the simulation against
// the analytic models, and the cost of the run. Each takes the job's summary and returns an element.

import { fmtDuration, h } from "../dom.js";
import { ANALYTIC_ROWS, REGIME_TEXT, SUMMARY_ROWS, fmtNum } from "../fields.js";

function relDiff(sim, model) {
  if (typeof sim !== "number" || typeof model !== "number" || model === 0) return null;
  return (sim - model) / Math.abs(model);
}

function diffCell(d) {
  if (d === null) return h("td", { class: "num", text: "–" });
  const a = Math.abs(d);
  const cls = a <= 0.1 ? "good" : a <= 0.25 ? "fair" : "poor";
  return h("td", { class: `num diff ${cls}`, text: `${d >= 0 ? "+" : "−"}${(a * 100).toFixed(1)} %` });
}

export function summaryPanel(s) {
  const dl = h("dl", { class: "kv", id: "summary" });
  for (const [key, label, unit, scale] of SUMMARY_ROWS) {
    if (typeof s[key] !== "number") continue;
    dl.append(h("dt", { text: label }), h("dd", { dataset: { key }, text: `${fmtNum(s[key] / scale, 4)} ${unit}` }));
  }
  const err = s.elastic_route_error; // solver.elastic_check = "static": explicit slopes vs the static solve
  if (err && typeof err === "object" && (typeof err.E_x === "number" || typeof err.E_y === "number")) {
    const pct = (v) => (typeof v === "number" ? `${v >= 0 ? "+" : ""}${fmtNum(100 * v, 2)} %` : "n/a");
    dl.append(h("dt", { text: "Explicit moduli vs static solve" }),
      h("dd", { dataset: { key: "elastic_route_error" }, text: `E_x ${pct(err.E_x)} · E_y ${pct(err.E_y)}` }));
  }
  const bb = s.broken_bonds;
  if (bb && typeof bb === "object") {
    dl.append(h("dt", { text: "Broken bonds" }), h("dd", { text:
      `${bb.interface ?? 0} interface · ${bb.tablet ?? 0} tablet · ${bb.mixed ?? 0} mixed` }));
  }
  const box = h("div", {}, h("h2", { text: "Summary" }), dl);
  const nBroken = bb && typeof bb === "object" ? (bb.interface ?? 0) + (bb.tablet ?? 0) + (bb.mixed ?? 0) : null;
  if (s.regime && nBroken === 0) {
    box.append(h("p", { class: "regime", id: "regime" }, h("strong", { text: "No failure yet" }),
      "No bond broke: the loading stopped in the elastic part (the strain cap of the spec), so the failure "
      + "regime cannot be told. Load further, or until failure, to see it."));
  } else if (s.regime) {
    box.append(h("div", { class: `regime r${s.regime}`, id: "regime" }, h("strong", { text: `Regime ${s.regime}` }),
      REGIME_TEXT[s.regime] || ""));
  } else if (s.regime === null && s.E !== undefined) {
    box.append(h("p", { class: "small muted", text: "A bulk sample has no failure regime." }));
  }
  return box;
}

export function analyticPanel(s) {
  const a = s.analytic || {};
  const body = h("tbody");
  for (const [simKey, modelKey, label, unit, scale] of ANALYTIC_ROWS) {
    const model = a[modelKey];
    if (typeof model !== "number") continue;
    // E_x, E_y are the static solve's (moduli_source "static"), also for a direction the run did not load
    const fromStatic = typeof s[`${simKey}_static`] === "number"
      && (s.moduli_source === "static" || typeof s[simKey] !== "number");
    const sim = typeof s[simKey] === "number" ? s[simKey] : s[`${simKey}_static`];
    const printed = a[`${modelKey}_printed`];
    body.append(h("tr", { dataset: { model: modelKey } },
      h("td", { text: fromStatic ? `${label} (static solve)` : label }),
      h("td", { class: "num", text: typeof sim === "number" ? `${fmtNum(sim / scale, 4)}` : "–" }),
      h("td", { class: "num", text: fmtNum(model / scale, 4) }),
      diffCell(relDiff(sim, model)),
      h("td", { class: "num muted", text: typeof printed === "number" ? fmtNum(printed / scale, 4) : "–" }),
      h("td", { class: "muted", text: unit })));
  }
  if (!body.children.length) return h("div", {}, h("h2", { text: "Analytic models" }),
    h("p", { class: "muted small", text: "No analytic value for this spec." }));
  return h("div", {}, h("h2", { text: "Simulation against the analytic models" }),
    h("div", { class: "table-wrap" }, h("table", { id: "analytic" },
      h("thead", {}, h("tr", {}, ["Quantity", "Simulated", "Model", "Difference", "Printed form", ""].map((t, i) =>
        h("th", { class: i > 0 && i < 5 ? "num" : null, text: t })))), body)),
    h("p", { class: "small muted", text: "Model: the consistent form of PHYSICS.md; printed form: as printed in the paper. "
      + "Difference = (simulated − model) / model." }));
}

export function costPanel(job) {
  const s = job.summary || {};
  const t = s.timings || {};
  const rows = [
    ["Particles", s.particles ?? job.particles], ["Bonds", s.bonds], ["Bond coordination Z_b", s.bond_coordination],
    ["Density D", s.density], ["Interface thickness", s.interface_thickness_diameters !== undefined
      ? `${fmtNum(s.interface_thickness_diameters, 3)} particle diameters` : undefined],
    ["Route", s.route ? (s.route_reason ? `${s.route}: ${s.route_reason}` : s.route) : undefined],
    [s.route === "implicit" || s.route === "sequential_linear" ? "Linear solves" : "Steps", s.steps],
    ["Wall time", fmtDuration(s.wall_time_s ?? job.wall_time_s)],
    ["Timings", Object.keys(t).length ? Object.entries(t).map(([k, v]) => `${k} ${fmtDuration(v)}`).join(" · ") : undefined],
    ["Engine", s.engine_version ?? job.engine_version], ["Attempts", job.attempts],
  ];
  return h("div", {}, h("h2", { text: "Cost" }), h("dl", { class: "kv", id: "cost" }, rows.filter(([, v]) => v !== undefined && v !== null)
    .flatMap(([k, v]) => [h("dt", { text: k }), h("dd", { text: typeof v === "number" ? v.toLocaleString("en") : v })])));
}
