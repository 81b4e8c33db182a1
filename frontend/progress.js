// Honest progress: what a running job is known to have done, and an ETA only where it has a basis.
// The worker sends, with each progress report, the estimate of contract/progress.py: direction k of
// n, the fraction done by strain (`strain_fraction`, runs with a strain cap only), the peak stress so
// far, the strain rate, and `eta_s` (null, with `eta_unknown` saying why, when there is no basis: a
// run to failure ends when the stress has fallen below a fraction of a peak not known in advance).

import { fmtNum } from "./fields.js";
import { fmtDuration, h } from "./dom.js";

/** {fraction (0-1 or null), eta (s or null), why (text when the ETA is unknown), p}. */
export function progressOf(job) {
  const p = job.progress || {};
  const honest = "strain_fraction" in p || "eta_unknown" in p; // a worker that sends the estimate
  let f;
  let eta = typeof p.eta_s === "number" ? p.eta_s : null;
  let why = p.eta_unknown || null;
  if (honest) {
    // capped: by strain; to failure: the directions already done (no guess at the current one)
    f = typeof p.strain_fraction === "number" ? p.strain_fraction
      : typeof p.direction_index === "number" && p.directions ? p.direction_index / p.directions : 0;
  } else {
    f = typeof p.fraction === "number" ? p.fraction : null; // an older worker's report
    if (eta === null) why = "no estimate";
  }
  if (job.status === "succeeded") { f = 1; eta = 0; why = null; }
  if (job.status === "queued") { f = 0; eta = null; } // a requeued job keeps its old report: it is waiting now
  return { fraction: f, eta, why, p, open: honest && typeof p.strain_fraction !== "number" };
}

export function progressBar(job) {
  const { fraction, eta, p, open } = progressOf(job);
  const pct = fraction === null ? 0 : Math.max(0, Math.min(1, fraction)) * 100;
  const cls = job.status === "succeeded" ? "bar done" : job.status === "failed" ? "bar bad" : open ? "bar open" : "bar";
  let label;
  if (job.status === "running") {
    const strain = typeof p.strain === "number" && p.direction ? `strain ${fmtNum(p.strain * 100, 3)} %` : "starting";
    label = open ? `${p.direction ? `${p.direction} ${(p.direction_index ?? 0) + 1}/${p.directions ?? 1} · ` : ""}${strain}`
      : `${pct.toFixed(0)} %${p.direction ? ` · ${strain}` : ""}`;
    label += eta !== null ? ` · ETA ${fmtDuration(eta)}` : " · ETA unknown";
  } else if (job.status === "queued") label = "waiting";
  else if (job.status === "cancelled" || job.status === "failed") label = job.status;
  else label = `${pct.toFixed(0)} %`;
  const bar = h("div", { class: cls, role: "progressbar", "aria-valuemin": "0", "aria-valuemax": "100",
    "aria-valuenow": pct.toFixed(1) }, h("span", { style: `width:${pct.toFixed(1)}%` }));
  return h("div", { class: "progress", dataset: { fraction: String(fraction ?? 0) } }, bar,
    h("span", { class: "eta", text: label }));
}

function mpa(pa) {
  return typeof pa === "number" ? `${fmtNum(pa / 1e6, 4)} MPa` : "–";
}

/** The line under a running job's bar: everything the last report knows, and the ETA or why not. */
export function liveText(job) {
  const { eta, why, p } = progressOf(job);
  if (!p.direction) return "Running: building the sample (packing, bonds, calibration) before the loading starts.";
  const stress = Array.isArray(p.stress) ? p.stress[p.direction === "transverse" ? 1 : 0] : p.stress;
  const parts = [`${p.direction} loading${p.directions ? ` (direction ${(p.direction_index ?? 0) + 1} of ${p.directions})` : ""}`,
    `strain ${fmtNum(p.strain * 100, 3)} %`];
  const peak = typeof p.peak_stress === "number" && p.peak_stress > 0 ? p.peak_stress : null;
  parts.push(`stress ${mpa(stress)}${peak ? ` (peak so far ${mpa(peak)}${typeof stress === "number"
    ? `, now ${fmtNum((100 * stress) / peak, 3)} % of it` : ""})` : ""}`);
  parts.push(`${p.broken_bonds ?? 0} broken bonds`);
  if (typeof p.strain_rate === "number") parts.push(`rate ${fmtNum(p.strain_rate * 100, 3)} % strain/s`);
  parts.push(`step ${p.step ?? "–"}`);
  parts.push(eta !== null ? `ETA ${fmtDuration(eta)} (${p.eta_basis || "from the progress fraction"})`
    : `ETA unknown${why ? `: ${why}` : ""}`);
  return parts.join(" · ");
}
