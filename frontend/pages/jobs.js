// The jobs page (#/jobs?status=&q=&limit=): the table of jobs, filtered and paged, updated live,
// with Cancel on a running job and the ticks that open the compare view; above it the queue line and
// the storage line (your stored results against your quota), pinned and purged jobs marked in the rows.

import { api } from "../api.js";
import { badge, fill, fmtDuration, fmtTime, h } from "../dom.js";
import { progressBar } from "../progress.js";
import { queueLine } from "../queue.js";
import { hasPath } from "../schema.js";
import { storageLine } from "../storage.js";
import { STATUSES, TERMINAL, ownerOf, poller } from "../ui.js";
import { compareHref } from "./compare.js";

export function pageJobs(app, params) {
  const state = { status: params.get("status") || "", q: params.get("q") || "", offset: 0,
    limit: Math.max(1, Math.min(1000, Number(params.get("limit")) || 20)) };
  const sizeSel = h("select", { id: "page-size", "aria-label": "jobs per page", onchange: (e) => {
    state.limit = Number(e.target.value); state.offset = 0; refresh();
  } }, [...new Set([10, 20, 50, 100, state.limit])].sort((x, y) => x - y).map((n) => h("option", { value: String(n), text: `${n} per page` })));
  sizeSel.value = String(state.limit);
  const tbody = h("tbody", { id: "jobs-body" });
  const pagerText = h("span", { id: "pager-text", class: "small muted" });
  const prev = h("button", { type: "button", class: "secondary small", id: "prev-page", text: "‹ Prev",
    onclick: () => { state.offset = Math.max(0, state.offset - state.limit); refresh(); } });
  const next = h("button", { type: "button", class: "secondary small", id: "next-page", text: "Next ›",
    onclick: () => { state.offset += state.limit; refresh(); } });
  const statusSel = h("select", { id: "filter-status", "aria-label": "status filter", onchange: (e) => {
    state.status = e.target.value; state.offset = 0; refresh();
  } }, h("option", { value: "", text: "all statuses" }), STATUSES.map((s) => h("option", { value: s, text: s })));
  statusSel.value = state.status;
  const search = h("input", { type: "search", id: "filter-name", placeholder: "filter by name", value: state.q,
    "aria-label": "filter by name" });
  let typing = null;
  search.addEventListener("input", () => {
    clearTimeout(typing);
    typing = setTimeout(() => { state.q = search.value.trim(); state.offset = 0; refresh(); }, 250);
  });
  const note = h("p", { class: "small muted", id: "jobs-note" });

  // compare: finished jobs ticked here (kept across pages and polls), opened as #/compare?ids=...
  const picked = new Set();
  const compareBtn = h("button", { type: "button", class: "secondary small", id: "compare-selected", disabled: true,
    onclick: () => { location.hash = compareHref([...picked]); }, text: "Compare" });
  const onPick = (jobId, on) => {
    if (on) picked.add(jobId); else picked.delete(jobId);
    compareBtn.disabled = picked.size < 2;
    compareBtn.textContent = picked.size ? `Compare ${picked.size}` : "Compare";
  };
  const queue = hasPath("/api/v1/queue") ? queueLine() : null;
  const storage = hasPath("/api/v1/me") ? storageLine() : null;
  app.append(h("div", { id: "page-jobs" },
    h("div", { class: "page-head" }, h("h1", { class: "grow", text: "Jobs" }),
      h("a", { class: "button", href: "#/submit", text: "New simulation" })),
    queue || storage ? h("div", { class: "panel slim" }, queue?.el, storage?.el) : null,
    h("div", { class: "panel" },
      h("div", { class: "toolbar" }, statusSel, search, compareBtn,
        h("span", { class: "small muted", text: "updates live · tick finished jobs to compare them" })),
      h("div", { class: "table-wrap" }, h("table", { class: "cards", id: "jobs-table" },
        h("thead", {}, h("tr", {}, ["Name", "Status", "Progress", "Owner", "Created", "Wall time", "", "Compare"].map((t, i) =>
          h("th", { class: i === 5 ? "num" : null, text: t })))), tbody)),
      h("div", { class: "pager" }, note, sizeSel, pagerText, prev, next))));

  let last = "";
  let lastStored = null; // what of the rows changes the storage line (not the progress of a running job)
  async function refresh() {
    const q = new URLSearchParams({ limit: String(state.limit), offset: String(state.offset) });
    if (state.status) q.set("status", state.status);
    if (state.q) q.set("name", state.q);
    const res = await api(`jobs?${q}`);
    const rows = res.data ?? res.jobs ?? res.items ?? (Array.isArray(res) ? res : []);
    const count = res.count ?? res.total ?? rows.length;
    const key = JSON.stringify([rows, count]);
    if (key === last) return true;
    last = key;
    const stored = JSON.stringify(rows.map((j) => [j.id, j.status, j.pinned, j.purged]));
    if (storage && stored !== lastStored) storage.refresh(); // a job ended, was pinned or purged
    lastStored = stored;
    if (rows.length === 0) {
      fill(tbody, h("tr", {}, h("td", { colspan: "8", class: "muted", text: state.status || state.q
        ? "No job matches the filter." : "No jobs yet: start one from New simulation." })));
    } else {
      patchRows(tbody, rows.map((job) => jobRow(job, refresh, picked, onPick)));
    }
    const end = Math.min(state.offset + rows.length, count);
    pagerText.textContent = count ? `${state.offset + 1}–${end} of ${count}` : "";
    prev.disabled = state.offset === 0;
    next.disabled = end >= count;
    return true;
  }
  const stop = poller(refresh);
  return () => { stop(); clearTimeout(typing); if (queue) queue.stop(); };
}

/**
 * Bring the rows of tbody to `fresh` (rows with data-id) without replacing what did not change.
 * A row whose job changed gets its cells swapped, except a cell marked `data-keep` that is still
 * marked so: the Cancel button stays the same element while its job runs. Replacing the whole
 * table on every poll would swap the button between a user's mouse-down and mouse-up, and the
 * browser then fires no click: the cancel would be silently lost.
 */
function patchRows(tbody, fresh) {
  const old = new Map([...tbody.querySelectorAll(":scope > tr[data-id]")].map((tr) => [tr.dataset.id, tr]));
  const wanted = new Set(fresh.map((tr) => tr.dataset.id));
  for (const tr of [...tbody.children]) if (!wanted.has(tr.dataset.id)) tr.remove();
  fresh.forEach((tr, i) => {
    let row = old.get(tr.dataset.id);
    if (!row) row = tr;
    else if (row.dataset.key !== tr.dataset.key) {
      Object.assign(row.dataset, tr.dataset);
      [...tr.cells].forEach((cell, j) => {
        const mine = row.cells[j];
        if (mine && mine.dataset.keep && mine.dataset.keep === cell.dataset.keep) return;
        if (mine) mine.replaceWith(cell); else row.append(cell);
      });
    }
    if (tbody.children[i] !== row) tbody.insertBefore(row, tbody.children[i] || null);
  });
}

function jobRow(job, refresh, picked = new Set(), onPick = () => {}) {
  const active = !TERMINAL.has(job.status);
  const asked = Boolean(job.cancel_requested);
  const cancel = active ? h("button", { type: "button", class: "danger small", "data-action": "cancel",
    disabled: asked, title: asked ? "cancel requested: the worker stops at its next progress report" : null,
    onclick: async (e) => {
      const btn = e.currentTarget;
      btn.disabled = true;
      try { await api(`jobs/${encodeURIComponent(job.id)}`, { method: "DELETE" }); }
      catch (err) { btn.disabled = false; alert(err.message); }
      refresh();
    }, text: asked ? "Cancelling…" : "Cancel" }) : null;
  return h("tr", { dataset: { id: job.id, status: job.status, key: JSON.stringify(job) } },
    h("td", { "data-label": "Name" }, h("a", { href: `#/jobs/${encodeURIComponent(job.id)}`, text: job.name || job.id }),
      job.pinned ? h("span", { class: "mark pinned", "data-mark": "pinned", title: "pinned: the retention sweep keeps "
        + "its result", text: "pinned" }) : null,
      job.purged ? h("span", { class: "mark purged", "data-mark": "purged", title: `result purged ${job.purged}`,
        text: "purged" }) : null),
    h("td", { "data-label": "Status" }, badge(job.status)),
    h("td", { "data-label": "Progress" }, progressBar(job)),
    h("td", { "data-label": "Owner", text: ownerOf(job) }),
    h("td", { "data-label": "Created", title: job.created || "", text: fmtTime(job.created) }),
    h("td", { "data-label": "Wall time", class: "num", text: fmtDuration(job.wall_time_s ?? job.summary?.wall_time_s) }),
    h("td", { "data-label": "", dataset: { keep: active ? `cancel:${asked}` : "" } }, cancel),
    h("td", { "data-label": "Compare", class: "pick" }, job.status === "succeeded" ? h("input", { type: "checkbox",
      "data-action": "compare", "aria-label": `compare ${job.name || job.id}`, checked: picked.has(job.id),
      onchange: (e) => onPick(job.id, e.target.checked) }) : null));
}
