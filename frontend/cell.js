// The deformed cell (issue 22): the particles of one state of one loaded direction (Σ_max, the end,
// Σ_init, or the reference), from GET /api/v1/jobs/{id}/states/{direction}/{state} (docs/results.md),
// drawn with plotly in WebGL (scattergl) beside the Fig. 14 map. Coloured by broken bonds per particle
// or by phase; one z-layer at a time or all projected; the server wraps every centre into the state's
// periodic cell. The markers follow the zoom (each particle at its diameter in data units). `drawCell`
// is the drawing function (also window.nacrelab.drawCell); tests/frontend/test_cell_viewer.py loads
// 80,000 particles through the states path and times a pan. A drag pans by the viewer's own code, with
// fewer particles drawn while the view moves (cell_pan.js).

import { api } from "./api.js";
import { attachPan, cancelPan } from "./cell_pan.js";
import { fill, h } from "./dom.js";
import { fmtNum } from "./fields.js";
import { draw } from "./plots.js";

const UM = 1e6; // drawn in µm
export const STATE_LABEL = { peak: "Σ_max (peak)", final: "end of the run", init: "Σ_init", reference: "reference (unloaded)" };
const STATE_ORDER = ["peak", "final", "init", "reference"];
const PHASES = [["tablet", "#8fa3b3"], ["interface", "#e0803a"]];
const LOADED = { axial: 0, transverse: 1 }; // the loaded stress component of each direction
const MAX_BUCKET = 12; // broken-bond counts drawn apart; higher ones share the last colour
// plotly's Viridis (the colour scale of the Fig. 14 map, backend/plots.py), sampled linearly
const VIRIDIS = ["#440154", "#48186a", "#472d7b", "#424086", "#3b528b", "#33638d", "#2c728e", "#26828e", "#21918c",
  "#1fa088", "#28ae80", "#3fbc73", "#5ec962", "#84d44b", "#addc30", "#d8e219", "#fde725"];

function viridis(t) {
  const f = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const k = Math.min(VIRIDIS.length - 2, Math.floor(f));
  const [a, b] = [VIRIDIS[k], VIRIDIS[k + 1]].map((c) => [1, 3, 5].map((j) => parseInt(c.slice(j, j + 2), 16)));
  const mix = a.map((v, j) => Math.round(v + (b[j] - v) * (f - k)));
  return `rgb(${mix.join(",")})`;
}

function layerOf(z, bz, layers) {
  const k = Math.floor((z / bz) * layers);
  return k < 0 ? 0 : k >= layers ? layers - 1 : k;
}

/** The plotly figure of a state `data` (the REST answer); `color` "broken" | "phase", `layer` "all"
 *  or a z-layer index; `width`, `height`: the plot's size in px, for the marker size. */
export function cellFigure(data, { color = "broken", layer = "all", width = 600, height = 450, uirevision } = {}) {
  const [bx, by, bz] = data.box;
  const layers = Math.max(1, data.layers || 1);
  const n = data.x.length;
  const pick = [];
  let rSum = 0;
  for (let i = 0; i < n; i++) {
    if (layer !== "all" && layerOf(data.z[i], bz, layers) !== layer) continue;
    pick.push(i);
    rSum += data.radius[i];
  }
  const rMean = pick.length ? rSum / pick.length : 0;
  // marker diameter in px: the mean particle diameter at the scale of the cell as fitted; once drawn,
  // followZoom keeps it at the particles' size in data units as the view zooms
  const pxPerM = Math.min(Math.max(width - 65, 50) / bx, Math.max(height - 105, 50) / by) / (1 + 2 * PAD);
  const size = markerSize(rMean, pxPerM);
  const traces = [];
  const hover = "x %{x:.4g} µm<br>y %{y:.4g} µm";
  if (color === "phase") {
    PHASES.forEach(([name, colour], ph) => {
      const idx = pick.filter((i) => data.phase[i] === ph);
      traces.push({ type: "scattergl", mode: "markers", name, x: Float32Array.from(idx, (i) => data.x[i] * UM),
        y: Float32Array.from(idx, (i) => data.y[i] * UM), marker: { color: colour, size, line: { width: 0 } },
        hovertemplate: `${hover}<br>${name}<extra></extra>` });
    });
  } else {
    // One trace per broken-bond count (at most MAX_BUCKET, the last one "or more"), each one colour of
    // Viridis (the colours of the Fig. 14 map beside it), the damaged ones drawn last, on top. Not one
    // trace with a colour array: plotly maps such an array through its scale again whenever it re-plots
    // the trace (with an axis constraint, on every pan: 4 times the time of a pan in the browser test).
    let max = 0;
    for (const i of pick) if (data.broken_bonds[i] > max) max = data.broken_bonds[i];
    const top = Math.min(max, MAX_BUCKET);
    const buckets = Array.from({ length: top + 1 }, () => []);
    for (const i of pick) buckets[Math.min(data.broken_bonds[i], top)].push(i);
    buckets.forEach((idx, k) => {
      if (!idx.length) return;
      const name = k === MAX_BUCKET && max > MAX_BUCKET ? `${k} or more` : String(k);
      traces.push({ type: "scattergl", mode: "markers", name,
        x: Float32Array.from(idx, (i) => data.x[i] * UM), y: Float32Array.from(idx, (i) => data.y[i] * UM),
        marker: { color: viridis(top ? k / top : 0), size, line: { width: 0 } },
        hovertemplate: `${hover}<br>broken bonds ${name}<extra></extra>` });
    });
  }
  const rect = (b, line) => ({ type: "rect", xref: "x", yref: "y", x0: 0, y0: 0, x1: b[0] * UM, y1: b[1] * UM,
    line, fillcolor: "rgba(0,0,0,0)" });
  const shapes = [rect(data.box, { color: "#14323d", width: 1.5 })];
  if (data.reference_box) shapes.unshift(rect(data.reference_box, { color: "#9a9a9a", width: 1, dash: "dot" }));
  const layerText = layer === "all" ? `all ${layers} z-layers projected`
    : `z-layer ${layer + 1} of ${layers} (z ${fmtNum((layer * bz * UM) / layers, 3)}–${fmtNum(((layer + 1) * bz * UM) / layers, 3)} µm)`;
  return {
    data: traces,
    layout: {
      title: { text: `${data.direction}, ${STATE_LABEL[data.state] || data.state}: ${layerText}`, font: { size: 13 } },
      template: "plotly_white", uirevision, shapes, hovermode: "closest", dragmode: "pan",
      xaxis: { title: { text: "x [µm]" }, zeroline: false },
      yaxis: { title: { text: "y [µm]" }, zeroline: false }, // one scale with x: drawCell
      legend: { title: { text: color === "phase" ? "phase" : "broken<br>bonds" }, itemsizing: "constant" },
      margin: { l: 55, r: 10, t: 60, b: 45 },
      meta: { rMean }, // [m] the mean radius of the particles drawn, for followZoom
    },
    // plotly's WebGL canvases default to twice the screen's pixels whatever the screen: on a 1x screen
    // that is 4 times the pixels to fill (measured: 80,000 particles panned in headless software WebGL,
    // 750 -> 360 ms a frame); the screen's own ratio keeps a 2x or 3x screen sharp
    config: { scrollZoom: true, plotGlPixelRatio: Math.min(3, Math.max(1, window.devicePixelRatio || 1)) },
  };
}

const MIN_PX = 2; // a particle stays visible however far the view zooms out
const MAX_PX = 200; // a handful of particles across the plot (WebGL also caps the size of a point)
/** The marker diameter [px] of particles of mean radius `rMean` [m] at `pxPerM` px per metre. */
function markerSize(rMean, pxPerM) {
  const d = 2 * rMean * pxPerM;
  return Number.isFinite(d) && d > 0 ? Math.min(MAX_PX, Math.max(MIN_PX, Math.round(d * 10) / 10)) : MIN_PX;
}

/** Markers at the particles' diameter in data units for the current view (after a zoom); a pan keeps
 *  the scale and changes nothing (a restyle of 80,000 WebGL points re-computes the traces). */
function followZoom(div) {
  const s = plotArea(div);
  const xr = div._fullLayout?.xaxis?.range;
  const rMean = div.layout?.meta?.rMean;
  if (!s || !xr || !(xr[1] > xr[0]) || !rMean || !div.data?.length) return;
  const size = markerSize(rMean, s.w / ((xr[1] - xr[0]) / UM));
  const now = div._fullData?.[0]?.marker?.size;
  if (typeof now === "number" && Math.abs(size - now) <= 0.05 * now) return; // the same within 5 %
  div.dataset.markerPx = String(size);
  window.Plotly.restyle(div, { "marker.size": size }).catch((err) => console.warn("restyle failed:", err.message || err));
}

// x and y keep one scale (µm per px) by the ranges drawCell sets, not by plotly's `scaleanchor`: with
// that constraint every pan re-runs the WebGL traces' plot step (2-4 times the JS of a pan of 80,000
// particles, measured in the browser test).
const PAD = 0.04; // the margin around the cell when it is fitted, of its size
const LEGEND_PX = 80; // room for the legend beside the plot (laptop widths)

function plotArea(div) {
  const s = div._fullLayout?._size;
  return s && s.w > 0 && s.h > 0 ? s : null;
}

/** The whole cell in view at one scale, centred. */
function fitRanges(s, box) {
  const [bx, by] = [box[0] * UM, box[1] * UM];
  const scale = Math.min(s.w / (bx * (1 + 2 * PAD)), s.h / (by * (1 + 2 * PAD)));
  const [hx, hy] = [s.w / scale / 2, s.h / scale / 2];
  return { "xaxis.range": [bx / 2 - hx, bx / 2 + hx], "yaxis.range": [by / 2 - hy, by / 2 + hy] };
}

/** The view about its centre with the stretched axis zoomed out to the other's scale (after a box
 *  zoom); null when x and y already have one scale (a pan, a scroll zoom). */
function equalRanges(div, s) {
  const xr = div._fullLayout?.xaxis?.range;
  const yr = div._fullLayout?.yaxis?.range;
  if (!xr || !yr) return null;
  const [dx, dy] = [xr[1] - xr[0], yr[1] - yr[0]];
  if (!(dx > 0 && dy > 0) || Math.abs((s.w / dx) / (s.h / dy) - 1) < 0.01) return null;
  const scale = Math.min(s.w / dx, s.h / dy);
  const [cx, cy] = [(xr[0] + xr[1]) / 2, (yr[0] + yr[1]) / 2];
  const [hx, hy] = [s.w / scale / 2, s.h / scale / 2];
  return { "xaxis.range": [cx - hx, cx + hx], "yaxis.range": [cy - hy, cy + hy] };
}

function same(div, ranges) {
  const close = (a, b) => a && b && Math.abs(a[0] - b[0]) + Math.abs(a[1] - b[1]) <= 1e-3 * Math.abs(b[1] - b[0]);
  return close(div._fullLayout?.xaxis?.range, ranges["xaxis.range"]) && close(div._fullLayout?.yaxis?.range, ranges["yaxis.range"]);
}

/** Keep one scale: a change of the axis ranges (pan, zoom) is evened out when it stretched one axis;
 *  anything else (a resize, the legend moved, a double-click reset, a new drawing) fits the cell. */
function keepScale(div, ranged) {
  const s = plotArea(div);
  if (!s || !div._cellBox) return;
  const want = ranged ? equalRanges(div, s) : fitRanges(s, div._cellBox);
  if (want && !same(div, want)) {
    window.Plotly.relayout(div, want).catch((err) => console.warn("relayout failed:", err.message || err));
  } else {
    followZoom(div); // at one scale: the markers at the particles' size in this view
  }
}

/** The plot's height for a cell of `box` in a div `width` px wide: the cell fills the width. */
function plotHeight(width, box) {
  const area = Math.max(width - 65 - LEGEND_PX, 100) * (box[1] / box[0]) * (1 + 2 * PAD);
  return Math.round(Math.min(560, Math.max(320, area + 105)));
}

/** Draw a state into `div` (plots.draw: errors in its place); returns true when drawn. The view (the
 *  axis ranges) stays across redraws with the same `uirevision`, else the cell is fitted; x and y
 *  keep one scale. The markers follow the zoom: each particle drawn at its diameter in data units. */
export function drawCell(div, data, opts = {}) {
  const width = div.clientWidth || 600;
  const height = plotHeight(width, data.box);
  if (div.style.height !== `${height}px`) div.style.height = `${height}px`;
  const fig = cellFigure(data, { width: width - LEGEND_PX, height, ...opts });
  const xr = div.layout?.xaxis?.range;
  const yr = div.layout?.yaxis?.range;
  const keep = div._cellRevision !== undefined && div._cellRevision === opts.uirevision && xr && yr;
  if (keep) {
    Object.assign(fig.layout.xaxis, { range: [...xr], autorange: false });
    Object.assign(fig.layout.yaxis, { range: [...yr], autorange: false });
  }
  cancelPan(div); // a drag in progress ends with these traces, not the ones it started with
  const ok = draw(div, fig, opts.uirevision);
  if (ok) {
    attachPan(div);
    div.dataset.drawn = div.dataset.points; // every particle of the figure (data-lod "pan": a subsample)
    div.dataset.lod = "full";
    div._cellRevision = opts.uirevision;
    div._cellBox = data.box;
    if (!div._cellScaleKept && typeof div.on === "function") {
      div._cellScaleKept = true;
      div.on("plotly_relayout", (ev) => keepScale(div, Object.keys(ev || {}).some((k) => /^[xy]axis\.range/.test(k))));
    }
    keepScale(div, Boolean(keep));
    requestAnimationFrame(() => keepScale(div, Boolean(keep))); // once plotly has its final layout (no-op if so)
    div.dataset.color = opts.color || "broken";
    div.dataset.layer = String(opts.layer ?? "all");
    div.dataset.cellState = data.state;
    div.dataset.direction = data.direction;
  }
  return ok;
}

function infoText(data) {
  const col = LOADED[data.direction] ?? 0;
  const stress = data.stress?.[col];
  const [bx, by] = data.box.map((v) => v * UM);
  return `strain ${fmtNum(100 * data.strain, 4)} %, σ_${col ? "yy" : "xx"} ${fmtNum(stress / 1e6, 4)} MPa, `
    + `${data.broken_bonds_total.toLocaleString("en")} bonds broken; ${data.n.toLocaleString("en")} particles in a `
    + `${fmtNum(bx, 4)} × ${fmtNum(by, 4)} µm cell (dotted: the reference cell). Drag to pan, scroll to zoom.`;
}

/** The card: controls (direction, state, colour, z) above the plot; `open()` loads the first state. */
export function cellView(jobId, plotCard, directions = []) {
  const enc = encodeURIComponent(jobId);
  const { card, div } = plotCard("Deformed cell", "plot-cell", { tall: true, note: "shown when the job has succeeded" });
  const sel = (id, label) => {
    const s = h("select", { id });
    return [s, h("label", { class: "control", for: id }, h("span", { text: label }), s)];
  };
  const [dirSel, dirLabel] = sel("cell-direction", "Direction");
  const [stateSel, stateLabel] = sel("cell-state", "State");
  const [colorSel, colorLabel] = sel("cell-color", "Colour");
  const [layerSel, layerLabel] = sel("cell-layer", "z");
  fill(colorSel, h("option", { value: "broken", text: "broken bonds" }), h("option", { value: "phase", text: "phase" }));
  const info = h("p", { class: "small muted", id: "cell-info" });
  div.before(h("div", { class: "toolbar cell-controls" }, dirLabel, stateLabel, colorLabel, layerLabel), info);
  const cache = new Map();
  let current = null;
  let loading = 0;

  const options = (s, values, labels, value) => {
    fill(s, values.map((v) => h("option", { value: String(v), text: labels(v) })));
    s.value = String(value);
  };
  if (directions.length) options(dirSel, directions, (d) => d, directions[0]);
  options(stateSel, ["peak", "final"], (s) => STATE_LABEL[s], "peak");

  function opts() {
    return { color: colorSel.value, layer: layerSel.value === "all" ? "all" : Number(layerSel.value),
      uirevision: `job:${jobId}:cell` };
  }

  function redraw() {
    if (current) drawCell(div, current, opts());
  }

  async function show() {
    const key = `${dirSel.value}/${stateSel.value}`;
    const ticket = ++loading;
    div.dataset.state = div.dataset.state === "ready" ? "ready" : "loading";
    let data = cache.get(key);
    if (!data) {
      try {
        data = await api(`jobs/${enc}/states/${key}`);
      } catch (err) {
        if (ticket !== loading) return;
        fill(div, h("p", { class: "plot-error", role: "alert", text: `This state could not be loaded: ${err.message}` }));
        div.dataset.state = "error";
        div.classList.remove("plot-ready");
        return;
      }
      cache.set(key, data);
    }
    if (ticket !== loading) return; // a later choice won
    current = data;
    options(dirSel, data.directions, (d) => d, data.direction);
    const states = STATE_ORDER.filter((s) => data.states.includes(s));
    options(stateSel, states, (s) => STATE_LABEL[s], data.state);
    const layer = layerSel.value || "all";
    options(layerSel, ["all", ...Array.from({ length: data.layers }, (_, k) => k)],
      (k) => (k === "all" ? "projected (all layers)" : `layer ${k + 1} of ${data.layers}`),
      layer === "all" || Number(layer) < data.layers ? layer : "all");
    info.textContent = infoText(data);
    redraw();
  }

  dirSel.addEventListener("change", show);
  stateSel.addEventListener("change", show);
  colorSel.addEventListener("change", redraw);
  layerSel.addEventListener("change", redraw);
  /** Load and draw the chosen state; `dirs`: the job's loaded directions, until the API has named them. */
  function open(dirs = []) {
    if (!current && dirs.length && !dirs.includes(dirSel.value)) options(dirSel, dirs, (d) => d, dirs[0]);
    return show();
  }
  return { card, div, open };
}
