// The audit view (#/audit, qa and admin): who did what to what and when, filtered by user, action
// (a whole action or its family), target and dates, over GET /api/audit.

import { api, query } from "./api.js";
import { h, fmtTime } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate } from "./app.js";

const filters = { user: "", action: "", target: "", date_from: "", date_to: "" };

function detailText(detail) {
  const text = JSON.stringify(detail || {});
  return text === "{}" ? "" : text.length > 240 ? `${text.slice(0, 240)}…` : text;
}

export function auditView(main) {
  const results = h("div", { id: "audit-results" });
  const actionSelect = h("select", { name: "action", id: "audit-action" }, h("option", { value: "" }, t("qa.any")));
  const input = (name, label, attrs = {}) => h("label", {}, h("span", {}, t(label)), h("input", { name, value: filters[name], autocomplete: "off", ...attrs }));
  const form = h("form", { class: "card filters", id: "audit-filters" },
    input("user", "audit.user", { id: "audit-user" }),
    h("label", {}, h("span", {}, t("audit.action")), actionSelect),
    input("target", "audit.target", { id: "audit-target" }),
    input("date_from", "runs.from", { type: "date" }), input("date_to", "qa.to", { type: "date" }),
    h("button", { type: "submit", class: "primary", id: "audit-search" }, t("qa.search")));
  main.replaceChildren(h("section", {}, h("h2", {}, t("audit.title")), form, results));

  async function search(event) {
    event?.preventDefault();
    for (const [key, value] of new FormData(form)) filters[key] = String(value).trim();
    try {
      const rows = await api(`/audit${query({ ...filters, limit: 500 })}`);
      results.replaceChildren(rows.length ? h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "audit-table" },
        h("thead", {}, h("tr", {}, ...["audit.at", "audit.user", "audit.action", "audit.target", "audit.detail"].map((k) => h("th", {}, t(k))))),
        h("tbody", {}, ...rows.map((row) => h("tr", {},
          h("td", {}, fmtTime(row.at)), h("td", {}, row.user || "–"), h("td", { class: "mono" }, row.action),
          h("td", { class: "mono" }, row.target || "–"), h("td", { class: "detail-json" }, detailText(row.detail)))))))
        : h("p", { class: "muted" }, t("audit.none")));
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
      toast(error.message, true);
    }
  }
  form.addEventListener("submit", search);
  api("/audit/actions").then((actions) => {
    const families = [...new Set(actions.map((a) => a.split(".")[0]))].filter((f) => !actions.includes(f));
    actionSelect.append(...families.map((f) => h("option", { value: f }, `${f}.*`)), ...actions.map((a) => h("option", { value: a }, a)));
    actionSelect.value = filters.action;
  }).catch(() => {}).finally(() => search());
  return () => {};
}
