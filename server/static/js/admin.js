// The admin views (#/admin): users (add, disable, enable, reset password), a user's tokens (create with a
// label and an expiry, the secret shown once, revoke), the stands' reference calibrations (each change is
// kept as history), and the procedures (read-only, plus "new version" for QA and admin).
//
// What it sends: POST /api/users {name, role, full_name?, password?}; PATCH /api/users/{name} {disabled};
// POST /api/users/{name}/password {password?}; POST /api/users/{name}/tokens {label?, expires_days?};
// DELETE /api/tokens/{id}; PUT /api/stands/{id}; GET and POST /api/procedures ({"toml"}).

import { api } from "./api.js";
import { h, fmtTime } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate, session } from "./app.js";
import { procedureDescription } from "./procedure.js";

const ROLES = ["operator", "qa", "admin"];

function secretBox(label, secret) {
  return h("div", { class: "secret", id: "secret-once" }, h("strong", {}, `${label}: `), h("span", { class: "secret-value" }, secret),
    h("div", { class: "muted" }, t("admin.shownOnce")));
}

function usersPanel(me, onTokens) {
  const panel = h("div", { class: "card", id: "admin-users" });
  const message = h("div", {});
  const name = h("input", { name: "name", id: "new-user-name", required: true, autocomplete: "off", pattern: "[A-Za-z0-9._@-]+" });
  const fullName = h("input", { name: "full_name", id: "new-user-full-name", autocomplete: "off" });
  const role = h("select", { name: "role", id: "new-user-role" }, ...ROLES.map((r) => h("option", { value: r }, t(`role.${r}`))));
  const password = h("input", { name: "password", id: "new-user-password", type: "password", autocomplete: "new-password", minlength: "10" });
  const form = h("form", { class: "inline-form", id: "add-user" },
    h("label", {}, h("span", {}, t("admin.userName")), name),
    h("label", {}, h("span", {}, t("admin.fullName")), fullName),
    h("label", {}, h("span", {}, t("admin.role")), role),
    h("label", {}, h("span", {}, t("admin.password")), password, h("small", { class: "muted" }, t("admin.passwordHint"))),
    h("button", { type: "submit", class: "primary" }, t("admin.addUser")));
  const list = h("div", {});
  panel.append(h("h3", {}, t("admin.users")), form, message, list);

  async function load() {
    const users = await api("/users");
    list.replaceChildren(h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "users-table" },
      h("thead", {}, h("tr", {}, ...["admin.userName", "admin.fullName", "admin.role", "admin.created", "qa.status", "admin.actions"].map((k) => h("th", {}, t(k))))),
      h("tbody", {}, ...users.map((user) => h("tr", { dataset: { user: user.name } },
        h("td", { class: "mono" }, user.name), h("td", {}, user.full_name || "–"), h("td", {}, t(`role.${user.role}`)),
        h("td", {}, fmtTime(user.created_at)),
        h("td", {}, h("span", { class: `badge ${user.disabled ? "status-revoked" : "status-valid"}` }, t(user.disabled ? "admin.disabled" : "admin.enabled"))),
        h("td", { class: "actions-cell" },
          user.name === me.name ? null : h("button", { type: "button", class: user.disabled ? "" : "danger", dataset: { action: "toggle" },
            onclick: () => setDisabled(user.name, !user.disabled) }, t(user.disabled ? "admin.enable" : "admin.disable")),
          h("button", { type: "button", dataset: { action: "password" }, onclick: () => resetPassword(user.name) }, t("admin.resetPassword")),
          h("button", { type: "button", dataset: { action: "tokens" }, onclick: () => onTokens(user.name) }, t("admin.tokens")))))))));
  }

  async function setDisabled(user, disabled) {
    try {
      await api(`/users/${encodeURIComponent(user)}`, { method: "PATCH", body: { disabled } });
      toast(t(disabled ? "admin.disabledMsg" : "admin.enabledMsg"));
      load();
    } catch (error) { toast(error.message, true); }
  }

  async function resetPassword(user) {
    try {
      const answer = await api(`/users/${encodeURIComponent(user)}/password`, { method: "POST", body: {} });
      message.replaceChildren(secretBox(`${t("admin.newPasswordFor")} ${user}`, answer.password));
    } catch (error) { toast(error.message, true); }
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = { name: name.value.trim(), role: role.value };
    if (fullName.value.trim()) body.full_name = fullName.value.trim();
    if (password.value) body.password = password.value;
    try {
      const created = await api("/users", { method: "POST", body });
      message.replaceChildren(secretBox(`${t("admin.passwordOf")} ${created.name}`, created.password));
      form.reset();
      load();
    } catch (error) { toast(error.message, true); }
  });
  load().catch((error) => toast(error.message, true));
  return panel;
}

function tokensPanel() {
  const panel = h("div", { class: "card", id: "admin-tokens" });
  let user = null;
  const message = h("div", {});
  const list = h("div", {});
  const label = h("input", { name: "label", id: "token-label", maxlength: "100", autocomplete: "off" });
  const days = h("input", { name: "expires_days", id: "token-days", type: "number", min: "1", max: "3650", value: "365" });
  const form = h("form", { class: "inline-form", id: "create-token" },
    h("label", {}, h("span", {}, t("admin.tokenLabel")), label),
    h("label", {}, h("span", {}, t("admin.expiresDays")), days),
    h("button", { type: "submit", class: "primary" }, t("admin.createToken")));
  const title = h("h3", {}, t("admin.tokens"));
  panel.append(title, h("p", { class: "muted", id: "tokens-hint" }, t("admin.pickUser")));

  async function load() {
    const tokens = await api(`/users/${encodeURIComponent(user)}/tokens`);
    list.replaceChildren(tokens.length ? h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "tokens-table" },
      h("thead", {}, h("tr", {}, ...["admin.tokenId", "admin.tokenLabel", "admin.created", "admin.expires", "qa.status", "admin.actions"].map((k) => h("th", {}, t(k))))),
      h("tbody", {}, ...tokens.map((token) => h("tr", { dataset: { token: token.id } },
        h("td", { class: "mono" }, token.id), h("td", {}, token.label || "–"), h("td", {}, fmtTime(token.created_at)),
        h("td", {}, token.expires_at ? fmtTime(token.expires_at) : "–"),
        h("td", {}, h("span", { class: `badge ${token.revoked_at ? "status-revoked" : "status-valid"}` },
          token.revoked_at ? `${t("admin.revoked")} ${fmtTime(token.revoked_at)}` : t("admin.live"))),
        h("td", {}, token.revoked_at ? null : h("button", { type: "button", class: "danger", onclick: () => revoke(token.id) }, t("qa.revoke"))))))))
      : h("p", { class: "muted" }, t("admin.noTokens")));
  }

  async function revoke(id) {
    try {
      await api(`/tokens/${id}`, { method: "DELETE" });
      toast(t("admin.tokenRevoked"));
      load();
    } catch (error) { toast(error.message, true); }
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = {};
    if (label.value.trim()) body.label = label.value.trim();
    if (days.value) body.expires_days = Number(days.value);
    try {
      const created = await api(`/users/${encodeURIComponent(user)}/tokens`, { method: "POST", body });
      message.replaceChildren(secretBox(t("admin.tokenFor").replace("{user}", user), created.token));
      label.value = "";
      load();
    } catch (error) { toast(error.message, true); }
  });

  return {
    panel,
    show(name) {
      user = name;
      title.textContent = `${t("admin.tokens")}: ${name}`;
      message.replaceChildren();
      panel.replaceChildren(title, form, message, list);
      load().catch((error) => toast(error.message, true));
      panel.scrollIntoView({ block: "nearest" });
    },
  };
}

function standsPanel() {
  const panel = h("div", { class: "card", id: "admin-stands" }, h("h3", {}, t("admin.stands")));
  const list = h("div", { class: "admin-grid" });
  panel.append(h("p", { class: "muted" }, t("admin.standsHint")), list);

  async function load() {
    const stands = await api("/stands");
    list.replaceChildren(...stands.map((stand) => {
      const field = (name, label, attrs = {}) => h("label", {}, h("span", {}, t(label)),
        h("input", { name, value: stand[name] ?? "", autocomplete: "off", ...attrs }));
      const form = h("form", { class: "inline-form stand-form", dataset: { stand: stand.id } },
        h("strong", {}, `${stand.name} (${stand.id})`),
        field("reference_certificate", "admin.refCertificate", { maxlength: "200" }),
        field("reference_due_date", "admin.refDue", { type: "date" }),
        field("reference_uncertainty_deg", "admin.refUncertainty", { type: "number", step: "0.001", min: "0.001", max: "10" }),
        field("traceability", "admin.traceability", { maxlength: "1000" }),
        h("div", { class: "row wrap" }, h("button", { type: "submit", class: "primary" }, t("admin.save")),
          h("a", { href: `#/stand/${stand.id}`, class: "button" }, t("admin.history"))));
      form.addEventListener("submit", async (event) => {
        event.preventDefault();
        const body = {};
        for (const [key, value] of new FormData(form)) {
          const text = String(value).trim();
          if (text !== "") body[key] = key === "reference_uncertainty_deg" ? Number(text) : text;
        }
        try {
          await api(`/stands/${encodeURIComponent(stand.id)}`, { method: "PUT", body });
          toast(t("admin.saved"));
          load();
        } catch (error) { toast(error.message, true); }
      });
      return form;
    }));
  }
  load().catch((error) => toast(error.message, true));
  return panel;
}

function proceduresPanel(me) {
  const panel = h("div", { class: "card", id: "admin-procedures" }, h("h3", {}, t("admin.procedures")));
  const list = h("div", {});
  const toml = h("textarea", { class: "toml", id: "procedure-toml", spellcheck: "false" });
  const form = h("form", { id: "new-procedure" }, h("label", {}, h("span", {}, t("admin.newVersion")), toml),
    h("div", { class: "row end" }, h("button", { type: "submit", class: "primary" }, t("admin.addVersion"))));
  const mayAdd = me.permissions.includes("certify") || me.permissions.includes("admin");
  panel.append(list, mayAdd ? form : null);

  async function load() {
    let procedures;
    try {
      procedures = await api("/procedures");
    } catch (error) {
      if (error.status === 404) {
        list.replaceChildren(h("p", { class: "muted", id: "procedures-empty" }, t("admin.noProcedures")));
        return;
      }
      throw error;
    }
    list.replaceChildren(procedures.length ? h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "procedures-table" },
      h("thead", {}, h("tr", {}, ...["admin.procedure", "admin.version", "admin.description", "admin.sha256"].map((k) => h("th", {}, t(k))))),
      h("tbody", {}, ...procedures.map((p) => h("tr", {}, h("td", { class: "mono" }, p.name), h("td", {}, p.version ?? "–"),
        h("td", {}, procedureDescription(p) || p.problem || "–"), h("td", { class: "mono muted" }, (p.sha256 || "").slice(0, 12)))))))
      : h("p", { class: "muted", id: "procedures-empty" }, t("admin.noProcedures")));
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      await api("/procedures", { method: "POST", body: { toml: toml.value } });
      toast(t("admin.versionAdded"));
      toml.value = "";
      load();
    } catch (error) { toast(error.message, true); }
  });
  load().catch((error) => toast(error.message, true));
  return panel;
}

export function adminView(main) {
  const me = session().me;
  if (!me.permissions.includes("admin")) {
    main.replaceChildren(h("p", { class: "bad" }, t("admin.only")));
    return () => {};
  }
  const tokens = tokensPanel();
  main.replaceChildren(h("section", { class: "admin-grid" }, h("h2", {}, t("admin.title")),
    usersPanel(me, (name) => tokens.show(name)), tokens.panel, standsPanel(), proceduresPanel(me)));
  api("/session").catch((error) => { if (error.status === 401) navigate("#/signin"); });
  return () => {};
}

