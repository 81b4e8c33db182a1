// Signing in: the token form, and who the token belongs to.

import { api } from "./api.js";
import { fill, h } from "./dom.js";
import { hasPath } from "./schema.js";

/** The sign-in panel in `app`; `onToken(token)` runs with what was pasted. */
export function showLoginForm(app, message, isError, onToken) {
  document.getElementById("nav").hidden = true;
  document.getElementById("who").hidden = true;
  const input = h("input", { id: "token-input", type: "password", placeholder: "nl_…", autocomplete: "off",
    "aria-label": "Access token" });
  const form = h("form", { onsubmit: async (e) => {
    e.preventDefault();
    await onToken(input.value.trim());
  } }, input, h("button", { type: "submit", id: "token-submit", text: "Sign in" }));
  fill(app, h("div", { class: "panel login", id: "login" },
    h("h1", { text: "Sign in to NacreLab" }),
    h("p", { class: "muted" }, "Paste the access token that ", h("code", { text: "nacrelab serve" }),
      " printed (the link it prints signs you in directly), or one from ", h("code", { text: "nacrelab user add NAME" }), "."),
    message ? h("p", { class: isError ? "form-error" : "notice", id: isError ? "login-error" : "login-note",
      role: isError ? "alert" : "status", text: message }) : null,
    form));
  input.focus();
}

/** The signed-in user ({name, is_admin}); throws the API's error (401: the token is not accepted). */
export async function whoAmI() {
  for (const path of ["me", "users/me"]) {
    if (hasPath(`/api/v1/${path}`)) return api(path);
  }
  await api("jobs?limit=1"); // no "me" endpoint: the token still has to work (401 otherwise)
  return { name: "signed in" };
}
