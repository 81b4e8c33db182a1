// The REST client of the dashboard: the bearer token (from #token= in the URL, kept in
// localStorage) and fetch with JSON, errors as ApiError carrying the API's 422 items.

export const API = "/api/v1";
const KEY = "nacrelab.token";

export class ApiError extends Error {
  constructor(status, detail) {
    super(typeof detail === "string" ? detail : Array.isArray(detail)
      ? detail.map((d) => d.msg || d.message || JSON.stringify(d)).join("; ")
      : detail && typeof detail.message === "string" ? `${detail.message} ${detail.action || ""}`.trim()  // 409 damaged result
        : `HTTP ${status}`);
    this.status = status;
    this.detail = detail;
  }
  /** The 422 items: [{field, msg, allowed, value}], fields as dotted spec paths. */
  get items() {
    return Array.isArray(this.detail) ? this.detail : [];
  }
}

/** Take the login link's token out of the address bar into localStorage (so it is not left in
 *  history). `nacrelab serve` prints `/#token=...`: a fragment is never sent to a server, so the token
 *  reaches no access log. `?token=` (links of earlier releases) is still taken, and removed. */
export function captureToken() {
  const url = new URL(window.location.href);
  const fragment = new URLSearchParams(url.hash.replace(/^#\/?/, ""));
  const t = fragment.get("token") || url.searchParams.get("token");
  if (t) {
    localStorage.setItem(KEY, t);
    url.searchParams.delete("token");
    history.replaceState(null, "", url.pathname + url.search + (fragment.has("token") ? "" : url.hash));
  }
  return getToken();
}

export function getToken() {
  return localStorage.getItem(KEY);
}

export function setToken(t) {
  if (t) localStorage.setItem(KEY, t);
  else localStorage.removeItem(KEY);
}

/** fetch a path under /api/v1 with the token. Returns parsed JSON (or the Response when raw). */
export async function api(path, { method = "GET", body, raw = false, signal } = {}) {
  const headers = { Accept: "application/json" };
  const token = getToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const res = await fetch(path.startsWith("/") ? path : `${API}/${path}`, {
    method, headers, signal, body: body === undefined ? undefined : JSON.stringify(body),
  });
  if (!res.ok) {
    let detail = `${res.status} ${res.statusText}`;
    try {
      const j = await res.json();
      detail = j.detail ?? j;
    } catch { /* not JSON */ }
    const err = new ApiError(res.status, detail);
    if (res.status === 401) window.dispatchEvent(new CustomEvent("nacrelab:unauthorized"));
    throw err;
  }
  if (raw) return res;
  if (res.status === 204) return null;
  const type = res.headers.get("content-type") || "";
  return type.includes("json") ? res.json() : res.text();
}

/** Download an authenticated file: fetch with the token, then save the blob under `filename`. */
export async function download(path, filename) {
  const res = await api(path, { raw: true });
  const blob = await res.blob();
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}
