// A study's sweep as typed on the submit page: the values of a parameter ("50, 200, 800", "50:4000:8",
// "50:4000:8 log"), the sweep in SI for the API, and the number of jobs it makes. Pure functions of the
// draft ({spec, mode, sweep: [{path, text}], seeds}); no DOM.

import { FIELD_BY_PATH, toSI } from "./fields.js";

/** Parse "50, 200, 800" or "50:4000:8" (linear) or "50:4000:8 log" into numbers (display units). */
export function parseValues(text) {
  const t = (text || "").trim();
  if (!t) return [];
  const m = t.match(/^(-?[\d.eE+-]+)\s*:\s*(-?[\d.eE+-]+)\s*:\s*(\d+)\s*(log)?$/i);
  if (m) {
    const [a, b, n] = [Number(m[1]), Number(m[2]), Number(m[3])];
    if (!Number.isFinite(a) || !Number.isFinite(b) || n < 1 || n > 1000) return null;
    if (n === 1) return [a];
    const out = [];
    for (let i = 0; i < n; i++) {
      const s = i / (n - 1);
      out.push(m[4] ? (a <= 0 || b <= 0 ? NaN : a * (b / a) ** s) : a + (b - a) * s);
    }
    return out.some(Number.isNaN) ? null : out.map((v) => Number(v.toPrecision(6)));
  }
  const vals = t.split(/[\s,;]+/).filter(Boolean).map(Number);
  return vals.some((v) => !Number.isFinite(v)) ? null : vals;
}

/** The sweep to send (SI, seeds included) and whether a row cannot be read. */
export function sweepSI(draft) {
  const sweep = {};
  let bad = false;
  for (const row of draft.sweep) {
    const f = FIELD_BY_PATH[row.path];
    const vals = parseValues(row.text);
    if (!f || !vals || vals.length === 0) { bad = true; continue; }
    sweep[row.path] = vals.map((v) => toSI(f, v));
  }
  const seeds = parseValues(draft.seeds);
  if (!seeds || seeds.length === 0 || seeds.some((s) => !Number.isInteger(s))) bad = true;
  else sweep["discretization.seed"] = seeds;
  return { sweep, bad };
}

/** How many jobs the sweep makes, and the factors ("3 E_i × 2 seeds"). */
export function jobCount(draft) {
  const parts = [];
  let n = 1;
  for (const row of draft.sweep) {
    const v = parseValues(row.text);
    const k = v ? v.length : 0;
    n *= k;
    parts.push(`${k} ${FIELD_BY_PATH[row.path]?.sym || FIELD_BY_PATH[row.path]?.label || row.path}`);
  }
  const s = parseValues(draft.seeds);
  const ns = s ? s.length : 0;
  n *= ns;
  parts.push(`${ns} seed${ns === 1 ? "" : "s"}`);
  return { n, parts };
}
