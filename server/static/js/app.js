// The single-page shell: sign-in, the header (views, language, user), hash routes, toasts, the reason dialog.
//   #/signin  #/operator  #/operator/STAND  #/run/ID  #/qa  #/certificate/ID

import { api } from "./api.js";
import { h } from "./dom.js";
import { t, setLang, applyStatic, onLangChange } from "./i18n.js";
import { operatorView } from "./operator.js";
import { runView } from "./run.js";
import { qaView, certificateView } from "./qa.js";
import { runsView } from "./runs.js";
import { standView } from "./stand.js";
import { auditView } from "./audit.js";
import { adminView } from "./admin.js";
import { fleetView } from "./fleet.js";

// The QA workspace's views (runs.js, stand.js, audit.js, admin.js): hash view -> [render, header tab].
const QA_ROUTES = { runs: [runsView, "runs"], stand: [standView, "runs"], audit: [auditView, "audit"], admin: [adminView, "admin"],
  fleet: [fleetView, "qa"] };

const state = { me: null, cleanup: null };
const main = () => document.getElementById("main");

export function session() { return state; }

export function navigate(hash) {
  if (location.hash === hash) route();
  else location.hash = hash;
}

let toastTimer = null;
export function toast(message, isError = false) {
  const el = document.getElementById("toast");
  el.textContent = message;
  el.className = `toast ${isError ? "error" : ""}`;
  el.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { el.hidden = true; }, isError ? 8000 : 3000);
}

/** Ask for a reason in the in-page dialog; resolves to the text, or null when cancelled.
 *  `message`: what confirming does; `confirm`: the confirm button's words; `danger`: a red confirm button. */
export function askReason(title, { message = "", confirm = null, danger = false } = {}) {
  const dialog = document.getElementById("reason-dialog");
  const text = document.getElementById("reason-text");
  const ok = document.getElementById("reason-ok");
  document.getElementById("reason-title").textContent = title;
  const note = document.getElementById("reason-message");
  note.textContent = message;
  note.hidden = !message;
  ok.textContent = confirm || t("dialog.confirm");
  ok.className = danger ? "danger-solid big" : "primary big";
  text.value = "";
  dialog.returnValue = "";
  dialog.showModal();
  text.focus();
  return new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      resolve(dialog.returnValue === "ok" && text.value.trim().length >= 3 ? text.value.trim() : null);
    }, { once: true });
  });
}

function signInView(root) {
  const name = h("input", { id: "signin-name", name: "name", autocomplete: "username", required: true });
  const password = h("input", { id: "signin-password", name: "password", type: "password", autocomplete: "current-password", required: true });
  const error = h("p", { class: "bad", id: "signin-error", hidden: true });
  const form = h("form", { class: "card signin", id: "signin-form" },
    h("h2", {}, t("signin.title")),
    h("label", {}, h("span", {}, t("signin.name")), name),
    h("label", {}, h("span", {}, t("signin.password")), password),
    error,
    h("button", { type: "submit", class: "primary big", id: "signin-submit" }, t("signin.submit")),
    h("small", { class: "muted" }, t("signin.help")));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      state.me = await api("/session", { method: "POST", body: { name: name.value.trim(), password: password.value } });
      renderHeader();
      navigate(state.me.role === "qa" ? "#/qa" : "#/operator");
    } catch (err) {
      error.hidden = false;
      error.textContent = err.message;
      password.select();
    }
  });
  root.replaceChildren(h("div", { class: "center" }, form));
  name.focus();
  return () => {};
}

function renderHeader() {
  const signedIn = Boolean(state.me);
  document.getElementById("tabs").hidden = !signedIn;
  document.getElementById("sign-out").hidden = !signedIn;
  const who = document.getElementById("who");
  who.hidden = !signedIn;
  who.textContent = signedIn ? `${state.me.name} · ${t(`role.${state.me.role}`)}` : "";
  const qaRoute = QA_ROUTES[location.hash.split("/")[1]];
  const view = qaRoute ? qaRoute[1] : location.hash.startsWith("#/qa") || location.hash.startsWith("#/certificate") ? "qa" : "operator";
  for (const tab of document.querySelectorAll("#tabs a")) {
    tab.classList.toggle("active", tab.dataset.view === view);
    tab.hidden = Boolean(tab.dataset.permission) && !(state.me && state.me.permissions.includes(tab.dataset.permission));
  }
}

async function route() {
  if (state.cleanup) state.cleanup();
  state.cleanup = null;
  const hash = location.hash || "#/operator";
  if (!state.me && hash !== "#/signin") {
    try {
      state.me = await api("/session");
    } catch {
      location.hash = "#/signin";
      return;
    }
  }
  renderHeader();
  const [, view, id] = hash.split("/");
  const root = main();
  if (view === "signin") state.cleanup = signInView(root);
  else if (view === "run" && id) state.cleanup = runView(root, id);
  else if (view === "qa") state.cleanup = qaView(root);
  else if (view === "certificate" && id) state.cleanup = certificateView(root, id);
  else if (QA_ROUTES[view]) state.cleanup = QA_ROUTES[view][0](root, id && decodeURIComponent(id));
  else state.cleanup = operatorView(root, view === "operator" && id ? decodeURIComponent(id) : null);
}

document.getElementById("sign-out").addEventListener("click", async () => {
  try { await api("/session", { method: "DELETE" }); } catch { /* signed out either way */ }
  state.me = null;
  renderHeader();
  navigate("#/signin");
});
for (const button of document.querySelectorAll("[data-lang]")) {
  button.addEventListener("click", () => setLang(button.dataset.lang));
}
onLangChange(() => route());
window.addEventListener("hashchange", route);
applyStatic();
route();
