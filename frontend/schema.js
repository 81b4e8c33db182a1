// The API's OpenAPI description, fetched once: the form's ranges (fields.js) and which optional
// endpoints exist, so a page never asks for something that is not there.

import { api } from "./api.js";
import { refreshFromSchema } from "./fields.js";

let openapi = null;

/** Fetch /openapi.json once; without it the fallback ranges of fields.js stay. */
export async function loadSchema() {
  if (openapi) return;
  try {
    openapi = await api("/openapi.json");
    refreshFromSchema(openapi);
  } catch { /* the fallback ranges of fields.js stay */ }
}

/** Whether the API documents a path (optional endpoints are used only when they exist, so the page
 * never asks for something that is not there). */
export function hasPath(path) {
  return Boolean(openapi?.paths?.[path]);
}

/** Names accepted by a plot endpoint, from the enum of its {name} parameter. */
export function plotNames(path) {
  const op = openapi?.paths?.[path]?.get;
  const p = (op?.parameters || []).find((x) => x.name === "name");
  const sch = p?.schema || {};
  return sch.enum || (sch.const ? [sch.const] : []) || [];
}
