// The compare view (#/compare?ids=a,b,...): finished jobs' stress-strain curves overlaid and their key
// numbers side by side, from GET /api/v1/compare (Python builds the figure and picks one unit a row);
// the spec fields that differ are listed. The address holds the ids: a link reopens the comparison.

import { api } from "../api.js";
import { FIELD_BY_PATH, fmtNum } from "../fields.js";
import { badge, fill, h } from "../dom.js";
import { draw, downloadPng } from "../plots.js";

// the table's columns: summary key, heading (the unit comes from the API's `units`)
const COLUMNS = [["E_x", "E_x"], ["E_y", "E_y"], ["sigma_init", "Σ_init"], ["sigma_max", "Σ_max"],
  ["strain_at_max", "strain at Σ_max"], ["dissipated_energy", "dissipated energy"], ["regime", "regime"],
  ["route", "route"]];

export function compareHref(ids) {
  return `#/compare?ids=${ids.map(encodeURIComponent).join(",")}`;
}

function valueText(v, unit) {
  if (typeof v === "number") return fmtNum(v / (unit?.scale || 1), 4);
  return v === null || v === undefined ? "–" : String(v);
}

function specValue(path, v) {
  const f = FIELD_BY_PATH[path];
  if (typeof v === "number" && f?.scale) return `${fmtNum(v / f.scale, 4)} ${f.unit || ""}`.trim();
  if (typeof v === "number") return `${fmtNum(v, 4)}${f?.unit ? " " + f.unit : ""}`;
  return v === undefined ? "(absent)" : JSON.stringify(v);
}

/** The page; `ids` from the address. Returns its teardown (nothing polls: finished jobs do not change). */
export function pageCompare(app, ids, { errorPanel }) {
  const root = h("div", { id: "page-compare" });
  app.append(root);
  const plot = h("div", { class: "plot tall", id: "plot-compare", dataset: { state: "waiting" } },
    h("div", { class: "plot-wait", text: "loading the curves…" }));
  const tableBox = h("div", { class: "table-wrap" });
  const differs = h("div", { id: "compare-differs" });
  const link = h("a", { id: "compare-link", href: compareHref(ids), text: "Link to this comparison" });
  root.append(h("div", { class: "page-head" }, h("h1", { class: "grow", text: `Compare ${ids.length} jobs` }), link),
    h("div", { class: "panel plot-card" }, h("div", { class: "plot-head" }, h("h2", { text: "Stress–strain" }),
      h("button", { type: "button", class: "secondary small", "data-png": "plot-compare", text: "PNG",
        onclick: () => downloadPng(plot, "compare-stress-strain") })), plot),
    h("div", { class: "panel" }, h("h2", { text: "Key numbers" }), tableBox),
    h("div", { class: "panel" }, h("h2", { text: "Spec fields that differ" }), differs));
  if (ids.length < 2) {
    fill(root, h("div", { class: "panel" }, h("h1", { text: "Pick at least two jobs" }),
      h("p", {}, "Tick two or more jobs in the ", h("a", { href: "#/jobs", text: "jobs table" }), " and press Compare.")));
    return () => {};
  }
  let alive = true;
  api(`compare?ids=${ids.map(encodeURIComponent).join(",")}`).then((res) => {
    if (!alive) return;
    root.dataset.jobs = String(res.jobs.length);
    draw(plot, res.plot, "compare");
    const head = h("tr", {}, h("th", { text: "Job" }), h("th", { text: "Status" }), COLUMNS.map(([k, label]) => {
      const u = res.units[k]?.unit;
      return h("th", { class: k === "route" || k === "regime" ? null : "num", text: u ? `${label} [${u}]` : label });
    }));
    const body = h("tbody", { id: "compare-body" }, res.jobs.map((j) => h("tr", { dataset: { id: j.id } },
      h("td", { "data-label": "Name" }, h("a", { href: `#/jobs/${encodeURIComponent(j.id)}`, text: j.name || j.id })),
      h("td", { "data-label": "Status" }, badge(j.status)),
      COLUMNS.map(([k, label]) => {
        const u = res.units[k];
        return h("td", { "data-label": u?.unit ? `${label} [${u.unit}]` : label, dataset: { key: k },
          class: k === "route" || k === "regime" ? null : "num", text: valueText(j.numbers[k], u) });
      }))));
    fill(tableBox, h("table", { class: "cards", id: "compare-table" }, h("thead", {}, head), body));
    const rows = Object.entries(res.differs || {});
    fill(differs, rows.length ? h("div", { class: "table-wrap" }, h("table", { id: "compare-differs-table" },
      h("thead", {}, h("tr", {}, h("th", { text: "Field" }), res.jobs.map((j) => h("th", { text: j.name || j.id })))),
      h("tbody", {}, rows.map(([path, vals]) => h("tr", { dataset: { path } }, h("td", { class: "mono", text: path }),
        vals.map((v) => h("td", { text: specValue(path, v) })))))))
      : h("p", { class: "muted", text: "None: the specs are the same but for the name." }));
  }).catch((err) => { if (alive) fill(root, errorPanel(err)); });
  return () => { alive = false; };
}
