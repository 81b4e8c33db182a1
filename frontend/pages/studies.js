// The studies page (#/studies): the table of studies with their sweep and progress, updated live.

import { api } from "../api.js";
import { badge, clear, fmtTime, h } from "../dom.js";
import { FIELD_BY_PATH } from "../fields.js";
import { progressBar } from "../progress.js";
import { ownerOf, poller, studyCounts } from "../ui.js";

export function pageStudies(app) {
  const tbody = h("tbody", { id: "studies-body" });
  app.append(h("div", { id: "page-studies" },
    h("div", { class: "page-head" }, h("h1", { class: "grow", text: "Studies" }),
      h("a", { class: "button", href: "#/submit?preset=fig15", text: "New study" })),
    h("div", { class: "panel" }, h("div", { class: "table-wrap" }, h("table", { class: "cards" },
      h("thead", {}, h("tr", {}, ["Name", "Status", "Swept", "Jobs", "Progress", "Owner", "Created"].map((t) => h("th", { text: t })))),
      tbody)))));
  let last = "";
  return poller(async () => {
    const res = await api("studies?limit=50");
    const rows = res.data ?? res.studies ?? (Array.isArray(res) ? res : []);
    const key = JSON.stringify(rows);
    if (key === last) return true;
    last = key;
    clear(tbody);
    if (!rows.length) tbody.append(h("tr", {}, h("td", { colspan: "7", class: "muted",
      text: "No studies yet: pick a study preset or switch the form to Study." })));
    for (const s of rows) {
      const c = studyCounts(s);
      tbody.append(h("tr", { dataset: { id: s.id } },
        h("td", { "data-label": "Name" }, h("a", { href: `#/studies/${encodeURIComponent(s.id)}`, text: s.name || s.id })),
        h("td", { "data-label": "Status" }, badge(s.status || "queued")),
        h("td", { "data-label": "Swept", text: Object.entries(s.sweep || {}).map(([p, v]) =>
          `${v.length} ${FIELD_BY_PATH[p]?.sym || (p === "discretization.seed" ? "seeds" : p)}`).join(" × ") }),
        h("td", { "data-label": "Jobs", class: "num", text: String(c.total) }),
        h("td", { "data-label": "Progress" }, progressBar({ status: c.done === c.total && c.total ? "succeeded" : "running",
          progress: { fraction: c.total ? c.done / c.total : 0 } })),
        h("td", { "data-label": "Owner", text: ownerOf(s) }),
        h("td", { "data-label": "Created", text: fmtTime(s.created) })));
    }
    return true;
  }, 3000);
}
