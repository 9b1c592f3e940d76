// The QA view: certificate search, and a certificate's detail with the error plots, PDF,
// coefficient file and JSON downloads, signature check, probe history, reissue and revoke.

import { api, query } from "./api.js";
import { h, fmt, fmtTime } from "./dom.js";
import { t, lang } from "./i18n.js";
import { toast, navigate, session, askReason } from "./app.js";
import { errorPlots } from "./plots.js";

const lastSearch = { q: "", date_from: "", date_to: "", stand: "", result: "", status: "" };

function resultBadge(result) {
  return h("span", { class: `badge result-${result}` }, t(`result.${result}`));
}

function statusBadge(status) {
  return h("span", { class: `badge status-${status}` }, t(`status.${status}`));
}

function certificateTable(rows) {
  if (!rows.length) return h("p", { class: "muted" }, t("qa.none"));
  return h("div", { class: "table-wrap" }, h("table", { class: "table", id: "certificate-table" },
    h("thead", {}, h("tr", {}, ...["qa.number", "qa.serial", "qa.stand", "qa.issued", "qa.result", "qa.status"]
      .map((key) => h("th", {}, t(key))))),
    h("tbody", {}, ...rows.map((row) => h("tr", { class: "clickable", onclick: () => navigate(`#/certificate/${row.id}`) },
      h("td", {}, h("a", { href: `#/certificate/${row.id}`, class: "mono" }, row.number)),
      h("td", { class: "mono" }, row.probe_serial), h("td", {}, row.stand_id || "–"),
      h("td", {}, fmtTime(row.issued_at)), h("td", {}, resultBadge(row.result)), h("td", {}, statusBadge(row.status)))))));
}

export function qaView(main) {
  const field = (name, label, attrs = {}) => h("label", {}, h("span", {}, t(label)),
    h("input", { name, value: lastSearch[name], ...attrs }));
  const choice = (name, label, values, prefix) => {
    const select = h("select", { name }, h("option", { value: "" }, t("qa.any")),
      ...values.map((v) => h("option", { value: v }, t(`${prefix}.${v}`))));
    select.value = lastSearch[name];
    return h("label", {}, h("span", {}, t(label)), select);
  };
  const results = h("div", { id: "results" });
  const standSelect = h("select", { name: "stand", id: "search-stand" }, h("option", { value: "" }, t("qa.anyStand")));
  api("/stands").then((stands) => {
    standSelect.append(...stands.map((s) => h("option", { value: s.name }, s.name)));
    standSelect.value = lastSearch.stand;
  }).catch(() => {});
  const form = h("form", { class: "card search", id: "search-form" },
    field("q", "qa.q", { id: "search-serial", autocomplete: "off", class: "mono" }),
    field("date_from", "qa.from", { type: "date" }), field("date_to", "qa.to", { type: "date" }),
    h("label", {}, h("span", {}, t("qa.stand")), standSelect),
    choice("result", "qa.result", ["pass", "fail"], "result"),
    choice("status", "qa.status", ["valid", "superseded", "revoked"], "status"),
    h("button", { type: "submit", class: "primary big", id: "search" }, t("qa.search")));
  main.replaceChildren(h("section", {}, h("div", { class: "row between wrap" }, h("h2", {}, t("qa.title")),
    h("a", { href: "#/fleet" }, `${t("fleet.link")} →`)), form, results));

  async function search(event) {
    event?.preventDefault();
    for (const [key, value] of new FormData(form)) lastSearch[key] = String(value).trim();
    try {
      results.replaceChildren(certificateTable(await api(`/certificates${query({ ...lastSearch, limit: 200 })}`)));
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
      toast(error.message, true);
    }
  }
  form.addEventListener("submit", search);
  search();
  return () => {};
}

function uncertaintyText(u) {
  return u && u.expanded_deg !== undefined && u.expanded_deg !== null ? `±${fmt(u.expanded_deg, 3)}°` : "–";
}

export function certificateView(main, id) {
  const me = session().me;
  main.replaceChildren(h("p", { class: "muted" }, "…"));

  async function load() {
    let row, check, history;
    try {
      row = await api(`/certificates/${id}`);
      [check, history] = await Promise.all([api(`/certificates/${id}/verify`), api(`/probes/${encodeURIComponent(row.probe_serial)}`)]);
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
      main.replaceChildren(h("p", { class: "bad" }, error.message));
      return;
    }
    const cert = row.certificate;
    const verification = cert.verification;
    const can = (permission) => me.permissions.includes(permission);
    const facts = [
      [t("qa.serial"), h("span", { class: "mono" }, cert.probe_serial)],
      [t("qa.stand"), `${cert.stand?.name || row.stand_id} (${row.stand_id})`],
      [t("qa.issued"), fmtTime(row.issued_at)],
      [t("run.operator"), cert.operator || "–"],
      [t("qa.inclination"), verification ? `${t("qa.max")} ${fmt(verification.inclination_error_deg?.max_abs, 4)}° · ${t("qa.rms")} ${fmt(verification.inclination_error_deg?.rms, 4)}°` : "–"],
      [t("qa.toolface"), verification ? `${t("qa.max")} ${fmt(verification.toolface_error_deg?.max_abs, 4)}° · ${t("qa.rms")} ${fmt(verification.toolface_error_deg?.rms, 4)}°` : "–"],
      [t("qa.uncertainty"), `${t("qa.inclination")} ${uncertaintyText(cert.uncertainty?.inclination)} · ${t("qa.toolface")} ${uncertaintyText(cert.uncertainty?.toolface)}`],
      [t("qa.signature"), h("span", { class: check.trusted_key ? "good" : "bad", id: "signature-check" },
        check.trusted_key ? `✓ ${t("qa.verified")}` : `✗ ${t("qa.notVerified")}: ${check.reason}`)],
    ];
    if (row.run_id) facts.unshift([t("qa.run"), h("a", { href: `#/run/${row.run_id}`, id: "run-link" }, `${t("runs.run")} ${row.run_id}`)]);
    if (row.supersedes) facts.push([t("qa.supersedes"), h("a", { href: `#/certificate/${row.supersedes}`, class: "mono" }, `${row.supersedes_number || row.supersedes} — ${row.supersede_reason}`)]);
    if (row.superseded_by) facts.push([t("qa.supersededBy"), h("a", { href: `#/certificate/${row.superseded_by}`, class: "mono" }, row.superseded_by_number || row.superseded_by)]);
    if (row.revoked_at) facts.push([t("qa.revokedBecause"), `${fmtTime(row.revoked_at)} · ${row.revoked_by}: ${row.revoke_reason}`]);

    const actions = h("div", { class: "row wrap actions" },
      h("a", { class: "button", href: `/api/certificates/${row.id}/pdf?lang=${lang()}`, target: "_blank", id: "pdf-link" }, t("qa.pdf")),
      h("a", { class: "button", href: `/api/certificates/${row.id}/pdf?download=true&lang=${lang()}`, download: `${row.number}.pdf`, id: "pdf-download" }, `${t("qa.pdf")} ⤓`),
      can("export") ? h("a", { class: "button", href: `/api/certificates/${row.id}/coefficients`, download: "", id: "coefficients-download" }, `${t("qa.coefficients")} ⤓`) : null,
      can("export") ? h("a", { class: "button", href: `/api/certificates/${row.id}/export`, download: `${row.number}.json` }, `${t("qa.json")} ⤓`) : null,
      can("certify") && row.status === "valid" ? h("button", { type: "button", id: "reissue", onclick: reissue }, t("qa.reissue")) : null,
      can("certify") && row.status !== "revoked" ? h("button", { type: "button", class: "danger", id: "revoke", onclick: revoke }, t("qa.revoke")) : null);

    main.replaceChildren(h("section", { class: "certificate" },
      h("a", { href: "#/qa", class: "back" }, `← ${t("qa.back")}`),
      h("div", { class: "row between wrap" },
        h("div", { class: "row" }, h("h2", { class: "mono", id: "certificate-number" }, row.number), resultBadge(row.result), statusBadge(row.status)),
        actions),
      h("div", { class: "grid-2" },
        h("div", { class: "card" }, h("dl", { class: "facts wide" }, ...facts.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]))),
        h("div", { class: "card" }, h("h3", {}, t("qa.history")), certificateTable(history.certificate_list.slice().reverse()))),
      h("div", { class: "card" }, errorPlots(verification))));

    async function reissue() {
      const reason = await askReason(`${t("qa.reissueTitle")} ${row.number}`);
      if (!reason) return;
      try {
        const issued = await api(`/certificates/${row.id}/reissue`, { method: "POST", body: { reason } });
        toast(`${t("msg.reissued")} ${issued.number}`);
        navigate(`#/certificate/${issued.id}`);
      } catch (error) { toast(error.message, true); }
    }

    async function revoke() {
      const reason = await askReason(`${t("qa.revokeTitle")} ${row.number}`);
      if (!reason) return;
      try {
        await api(`/certificates/${row.id}/revoke`, { method: "POST", body: { reason } });
        toast(t("msg.revoked"));
        load();
      } catch (error) { toast(error.message, true); }
    }
  }
  load();
  return () => {};
}
