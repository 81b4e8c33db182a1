// Figures are built in Python (plotly JSON from the plot endpoints); the page only draws them, with
// Plotly.react inside try/catch so one bad figure shows an error in its own place and never blanks the
// page. A fixed uirevision keeps the user's zoom and hidden traces across live updates.

import { api } from "./api.js";

const CONFIG = { responsive: true, displaylogo: false, toImageButtonOptions: { format: "png", scale: 2 } };

// On a phone the legend goes under the plot, so the axes keep the width (re-applied when the
// window crosses the breakpoint: a rotated phone, a resized window).
const PHONE = window.matchMedia("(max-width: 760px)");

function phoneLayout(layout) {
  return { legend: { ...(layout.legend || {}), orientation: "h", x: 0, y: -0.25, yanchor: "top" },
    margin: { l: 55, r: 10, t: 40, b: 40 } };
}

PHONE.addEventListener("change", () => {
  for (const div of document.querySelectorAll(".plot-ready")) {
    try {
      const base = div._nacrelabLayout || {};
      window.Plotly.relayout(div, PHONE.matches ? phoneLayout(base)
        : { legend: base.legend || { orientation: "v", x: 1.02, y: 1, yanchor: "auto" }, margin: base.margin || {} });
    } catch (err) {
      console.warn("relayout failed:", err.message || err);
    }
  }
});

function showError(div, message) {
  try { if (window.Plotly && div.data) window.Plotly.purge(div); } catch { /* nothing drawn */ }
  div.classList.add("plot-failed");
  div.classList.remove("plot-ready");
  div.dataset.state = "error";
  div.innerHTML = "";
  const p = document.createElement("p");
  p.className = "plot-error";
  p.setAttribute("role", "alert");
  p.textContent = `This plot could not be drawn: ${message}`;
  div.appendChild(p);
}

/** Draw a plotly figure ({data, layout}) into div; on failure show the error in its place. */
export function draw(div, fig, uirevision) {
  try {
    if (!window.Plotly) throw new Error("plotly.js did not load");
    if (!fig || !Array.isArray(fig.data)) throw new Error("the server sent no figure");
    if (div.dataset.state !== "ready") {
      // the first drawing replaces the placeholder (or an earlier error message)
      div.classList.remove("plot-failed");
      div.innerHTML = "";
    }
    const layout = { ...(fig.layout || {}), autosize: true };
    delete layout.width;
    delete layout.height;
    if (uirevision) layout.uirevision = uirevision;
    if (PHONE.matches) Object.assign(layout, phoneLayout(layout));
    div._nacrelabLayout = { legend: fig.layout?.legend, margin: fig.layout?.margin };
    window.Plotly.react(div, fig.data, layout, { ...CONFIG, ...(fig.config || {}) });
    const points = fig.data.reduce((n, t) => n + (t.x?.length || t.y?.length || t.z?.length || 0), 0);
    div.dataset.state = "ready";
    div.dataset.points = String(points);
    div.classList.add("plot-ready");
    return true;
  } catch (err) {
    showError(div, err.message || String(err));
    return false;
  }
}

/** Fetch a figure from a plot endpoint and draw it; errors (HTTP or drawing) land in the div. */
export async function load(div, path, uirevision) {
  div.dataset.state = div.dataset.state === "ready" ? "ready" : "loading";
  try {
    const fig = await api(path);
    return draw(div, typeof fig === "string" ? JSON.parse(fig) : fig, uirevision);
  } catch (err) {
    showError(div, err.message || String(err));
    return false;
  }
}

export function downloadPng(div, filename) {
  if (!window.Plotly || div.dataset.state !== "ready") return;
  window.Plotly.downloadImage(div, { format: "png", filename, width: 1200, height: 700, scale: 1 });
}
