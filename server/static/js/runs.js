// The runs view (#/runs): every run in every state with filters (stand, state, serial, operator, dates),
// each linked to its run page and its certificate; above it a card per stand with its last result and health.

import { api, query } from "./api.js";
import { h, fmtTime } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate } from "./app.js";
import { standSummaryCard } from "./stand.js";

const STATES = ["queued", "running", "paused", "suspended", "aborted", "failed", "completed"];
const filters = { stand_id: "", state: "", probe_serial: "", operator: "", date_from: "", date_to: "" };

function stateBadge(state) {
  return h("span", { class: `badge state-${state}` }, t(`state.${state}`));
}

function runsTable(runs, certificates) {
  if (!runs.length) return h("p", { class: "muted", id: "runs-none" }, t("runs.none"));
  const byRun = new Map();
  for (const c of certificates) if (c.run_id && (!byRun.has(c.run_id) || c.id < byRun.get(c.run_id).id)) byRun.set(c.run_id, c);
  return h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "runs-table" },
    h("thead", {}, h("tr", {}, ...["runs.run", "qa.stand", "qa.serial", "run.operator", "qa.status", "runs.started", "runs.ended",
      "run.poses", "run.certificate"].map((key) => h("th", {}, t(key))))),
    h("tbody", {}, ...runs.map((run) => {
      const cert = byRun.get(run.id);
      return h("tr", { dataset: { run: run.id } },
        h("td", {}, h("a", { href: `#/run/${run.id}`, class: "mono run-link" }, `#${run.id}`)),
        h("td", {}, h("a", { href: `#/stand/${run.stand_id}` }, run.stand_id)),
        h("td", { class: "mono" }, run.probe_serial), h("td", {}, run.operator),
        h("td", {}, stateBadge(run.state), run.reason_message && run.state !== "completed"
          ? h("div", { class: "muted small" }, run.reason_message) : null),
        h("td", {}, fmtTime(run.created_at)),
        h("td", {}, ["aborted", "failed", "completed"].includes(run.state) ? fmtTime(run.state_at) : "–"),
        h("td", {}, `${run.poses_done}/${run.poses_total ?? "?"}`),
        h("td", {}, cert ? h("a", { href: `#/certificate/${cert.id}`, class: "mono certificate-link" }, cert.number,
          " ", h("span", { class: `badge result-${cert.result}` }, t(`result.${cert.result}`))) : "–"));
    }))));
}

export function runsView(main) {
  const cards = h("div", { class: "summary-cards", id: "stand-summaries" });
  const results = h("div", { id: "runs-results" });
  const standSelect = h("select", { name: "stand_id", id: "runs-stand" }, h("option", { value: "" }, t("qa.any")));
  const stateSelect = h("select", { name: "state", id: "runs-state" }, h("option", { value: "" }, t("qa.any")),
    ...STATES.map((s) => h("option", { value: s }, t(`state.${s}`))));
  stateSelect.value = filters.state;
  const input = (name, label, attrs = {}) => h("label", {}, h("span", {}, t(label)), h("input", { name, value: filters[name], ...attrs }));
  const form = h("form", { class: "card filters", id: "runs-filters" },
    h("label", {}, h("span", {}, t("qa.stand")), standSelect),
    h("label", {}, h("span", {}, t("qa.status")), stateSelect),
    input("probe_serial", "qa.serial", { class: "mono", autocomplete: "off", id: "runs-serial" }),
    input("operator", "run.operator", { autocomplete: "off" }),
    input("date_from", "runs.from", { type: "date" }), input("date_to", "qa.to", { type: "date" }),
    h("button", { type: "submit", class: "primary", id: "runs-search" }, t("qa.search")));
  main.replaceChildren(h("section", {}, h("div", { class: "row between wrap" }, h("h2", {}, t("runs.title")),
    h("a", { href: "#/fleet", id: "fleet-link" }, `${t("fleet.link")} →`)), cards, form, results));

  async function loadStands() {
    const stands = await api("/stands");
    cards.replaceChildren(...stands.map(standSummaryCard));
    standSelect.replaceChildren(h("option", { value: "" }, t("qa.any")),
      ...stands.map((s) => h("option", { value: s.id }, `${s.name} (${s.id})`)));
    standSelect.value = filters.stand_id;
  }

  async function search(event) {
    event?.preventDefault();
    for (const [key, value] of new FormData(form)) filters[key] = String(value).trim();
    try {
      const [runs, certificates] = await Promise.all([api(`/runs${query({ ...filters, limit: 500 })}`),
        api(`/certificates${query({ stand_id: filters.stand_id, limit: 1000 })}`)]);
      results.replaceChildren(runsTable(runs, certificates));
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
      toast(error.message, true);
    }
  }
  form.addEventListener("submit", search);
  loadStands().then(() => search()).catch((error) => {
    if (error.status === 401) navigate("#/signin");
    else toast(error.message, true);
  });
  return () => {};
}
