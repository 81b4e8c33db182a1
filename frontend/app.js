// NacreLab dashboard, the entry module (index.html's <script type="module">): sign-in, the signed-in
// user in the top bar, and the router on every change of the address. The pages are in pages/, one
// module each (router.js maps an address to one). Plain ES modules, no build step. The API is the
// source of truth; the pages poll it.

import { captureToken, getToken, setToken } from "./api.js";
import { cellFigure, drawCell } from "./cell.js";
import { FIELDS } from "./fields.js";
import { showLoginForm, whoAmI } from "./login.js";
import { forgetDraft } from "./pages/submit.js";
import { draw } from "./plots.js";
import { route, stopPage } from "./router.js";
import { loadSchema } from "./schema.js";
import { parseValues } from "./sweep.js";

const app = document.getElementById("app");
let me = null; // {name, is_admin} when known

function showLogin(message, isError = true) {
  stopPage();
  showLoginForm(app, message, isError, async (token) => {
    setToken(token);
    await start();
  });
}

function signOut() {
  setToken(null);
  me = null;
  forgetDraft();
  location.hash = "#/jobs";
  showLogin("Signed out: the token is no longer kept in this browser.", false);
}

async function start() {
  await loadSchema();
  if (!getToken()) return showLogin();
  try {
    me = await whoAmI();
  } catch (err) {
    me = null;
    if (err.status === 401) {
      setToken(null);
      return showLogin("That token was not accepted. Check it, or ask for a new one with nacrelab user add.");
    }
    return showLogin(`The service did not answer: ${err.message}`);
  }
  document.getElementById("nav").hidden = false;
  document.getElementById("who").hidden = false;
  document.getElementById("user-name").textContent = (me.name || "") + (me.is_admin && me.name !== "admin" ? " (admin)" : "");
  route(app);
}

window.addEventListener("hashchange", () => { if (me) route(app); });
window.addEventListener("nacrelab:unauthorized", () => {
  if (me) {
    me = null;
    setToken(null);
    showLogin("Your session ended (the token is no longer accepted).");
  }
});
document.getElementById("sign-out").addEventListener("click", signOut);
captureToken();
start();

// for the console and the tests
window.nacrelab = { draw, drawCell, cellFigure, parseValues, FIELDS };
