// Pieces shared by the pages: job states, the owner's name, a study's counts, the page's poller, the
// error panel and the plot card. Pages import them; this module imports no page.

import { ApiError } from "./api.js";
import { downloadPng } from "./plots.js";
import { h } from "./dom.js";

export const POLL_MS = 1500;
export const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
export const STATUSES = ["queued", "running", "succeeded", "failed", "cancelled"];

export function ownerOf(x) {
  return x.owner_name ?? (typeof x.owner === "object" && x.owner ? x.owner.name : x.owner) ?? "–";
}

/** A poller that stops with the page; `fn` returns false to stop early. */
export function poller(fn, ms = POLL_MS) {
  let timer = null;
  let stopped = false;
  const tick = async () => {
    if (stopped) return;
    let again = true;
    try {
      again = (await fn()) !== false;
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) again = false;
      else console.warn("poll failed:", err.message || err);
    }
    if (!stopped && again) timer = setTimeout(tick, document.hidden ? ms * 4 : ms);
  };
  tick();
  return () => { stopped = true; clearTimeout(timer); };
}

/** A study's job counts: total, finished (any terminal state), and by state. */
export function studyCounts(s) {
  const counts = s.counts || {};
  const total = Object.values(counts).reduce((x, y) => x + y, 0) || (s.jobs || []).length;
  const done = ["succeeded", "failed", "cancelled"].reduce((x, k) => x + (counts[k] || 0), 0);
  return { total, done, counts };
}

export function errorPanel(err) {
  return h("div", { class: "panel" }, h("h1", { text: err.status === 404 ? "Not found" : "Something went wrong" }),
    h("p", { class: "error-box", text: err.message || String(err) }), h("a", { href: "#/jobs", text: "Back to the jobs" }));
}

export function plotCard(title, id, { tall = false, note = "" } = {}) {
  const div = h("div", { class: tall ? "plot tall" : "plot", id, dataset: { state: "waiting" } },
    h("div", { class: "plot-wait", text: note || "waiting for data…" }));
  const png = h("button", { type: "button", class: "secondary small", "data-png": id, text: "PNG",
    title: "download this plot as PNG", onclick: () => downloadPng(div, id) });
  return { card: h("div", { class: "panel plot-card" }, h("div", { class: "plot-head" }, h("h2", { text: title }), png), div), div };
}
