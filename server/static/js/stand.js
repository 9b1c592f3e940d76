// A stand's page (#/stand/ID): its record, last run, reference history and health charts
// (GET /api/stands/{id}/trend: one point per completed run, control limits, out-of-control points),
// with QA's acknowledgement. standSummaryCard() is the compact card the runs view (and any stand card) shows.

import { api } from "./api.js";
import { h, svg, fmt, fmtTime } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate, session, askReason } from "./app.js";

export function healthBadge(stand) {
  if (stand.out_of_control) return h("span", { class: "badge health-ooc" }, t("health.ooc"));
  return h("span", { class: "badge health-ok" }, t("health.ok"));
}

export function lastRunText(last) {
  if (!last) return t("stand.noRuns");
  const result = last.result ? t(`result.${last.result}`) : t(`state.${last.state}`);
  return `${result} · ${fmtTime(last.at)}`;
}

/** The compact card of one stand (a GET /api/stands or /api/stands/status item): last result, when, health. */
export function standSummaryCard(stand) {
  const id = stand.id || stand.stand_id;
  const last = stand.last_run;
  return h("a", { class: `card summary-card ${stand.out_of_control ? "ooc" : "ok"}`, href: `#/stand/${id}`,
    dataset: { stand: id } },
  h("div", { class: "row between" }, h("strong", {}, stand.name), healthBadge(stand)),
  h("span", { class: "muted mono" }, id),
  h("span", { class: "last-run" }, `${t("stand.lastRun")}: `,
    last ? h("span", { class: last.result === "fail" || last.state !== "completed" ? "bad" : "good" }, lastRunText(last))
      : t("stand.noRuns")));
}

const METRICS = [
  ["pose_error_deg", "health.poseError", 4],
  ["verification_rms_inclination_deg", "health.rmsInclination", 4],
  ["verification_rms_toolface_deg", "health.rmsToolface", 4],
  ["probe_noise", "health.probeNoise", 6],
];

/** One individuals chart in SVG: the metric run by run, its centre line and 3σ limit, out-of-control points red. */
export function trendChart(points, limits, key, title, digits) {
  const W = 560, H = 230, M = { left: 72, right: 16, top: 30, bottom: 36 };
  const values = points.map((p) => p[key]).filter((v) => v !== null && v !== undefined);
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, class: "chart", role: "img", "aria-label": title, "data-metric": key });
  root.append(svg("text", { x: M.left, y: 16, class: "title" }, title));
  if (!values.length) {
    root.append(svg("text", { x: M.left, y: H / 2 }, t("health.noPoints")));
    return root;
  }
  const lim = limits && limits.metrics ? limits.metrics[key] : null;
  const top = Math.max(...values, lim ? lim.ucl : 0) * 1.15 || 1;
  const x = (i) => M.left + (points.length === 1 ? 0.5 : i / (points.length - 1)) * (W - M.left - M.right);
  const y = (v) => M.top + (1 - v / top) * (H - M.top - M.bottom);
  for (let k = 0; k <= 4; k += 1) {
    const v = (top * k) / 4;
    root.append(svg("line", { x1: M.left, x2: W - M.right, y1: y(v), y2: y(v), class: "grid" }));
    root.append(svg("text", { x: M.left - 6, y: y(v) + 4, "text-anchor": "end" }, v.toFixed(digits)));
  }
  if (lim) {
    root.append(svg("line", { x1: M.left, x2: W - M.right, y1: y(lim.center), y2: y(lim.center), class: "center" }));
    root.append(svg("line", { x1: M.left, x2: W - M.right, y1: y(lim.ucl), y2: y(lim.ucl), class: "limit" }));
    root.append(svg("text", { x: W - M.right, y: y(lim.ucl) - 4, "text-anchor": "end" }, `UCL ${lim.ucl.toFixed(digits)}`));
  }
  const drawn = points.map((p, i) => [p, i]).filter(([p]) => p[key] !== null && p[key] !== undefined);
  root.append(svg("polyline", { class: "line", points: drawn.map(([p, i]) => `${x(i)},${y(p[key])}`).join(" ") }));
  for (const [p, i] of drawn) {
    const flagged = p.rules.some((rule) => rule.startsWith(`${key}:`));
    const dot = svg("circle", { cx: x(i), cy: y(p[key]), r: flagged ? 5 : 3.5,
      class: `pt ${flagged ? (p.acknowledged ? "acked" : "ooc") : ""}` },
    svg("title", {}, `${t("runs.run")} ${p.run_id} · ${fmtTime(p.at)} · ${p[key].toFixed(digits)}${flagged ? ` · ${p.rules.join(", ")}` : ""}`));
    root.append(dot);
  }
  root.append(svg("text", { x: M.left, y: H - 10 }, `${t("runs.run")} ${points[0].run_id}`));
  root.append(svg("text", { x: W - M.right, y: H - 10, "text-anchor": "end" }, `${t("runs.run")} ${points[points.length - 1].run_id}`));
  return root;
}

export function standView(main, id) {
  const me = session().me;
  main.replaceChildren(h("p", { class: "muted" }, "…"));

  async function load() {
    let stand, trend, references;
    try {
      [stand, trend, references] = await Promise.all([api(`/stands/${encodeURIComponent(id)}`),
        api(`/stands/${encodeURIComponent(id)}/trend`), api(`/stands/${encodeURIComponent(id)}/references`)]);
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
      main.replaceChildren(h("p", { class: "bad" }, error.message));
      return;
    }
    const last = stand.last_run;
    const status = trend.limits.status === "baseline"
      ? h("span", { class: "badge health-baseline" }, `${t("health.baseline")} ${trend.points.length}/${trend.limits.baseline_runs}`)
      : healthBadge(trend);
    const canAck = me.permissions.includes("certify");
    const warning = trend.out_of_control ? h("div", { class: "warn-box", id: "ooc-warning" },
      `${t("health.oocSince")} ${trend.unacknowledged.join(", ")}. ${t("health.ackHint")}`) : null;
    const facts = [
      [t("stand.lastRun"), last ? h("span", {}, h("a", { href: `#/run/${last.run_id}` }, `${t("runs.run")} ${last.run_id}`),
        ` · ${lastRunText(last)}`, last.certificate_id ? [" · ", h("a", { href: `#/certificate/${last.certificate_id}`, class: "mono" }, last.number)] : null)
        : t("stand.noRuns")],
      [t("admin.refCertificate"), stand.reference_certificate || "–"],
      [t("admin.refDue"), h("span", { class: stand.overdue ? "bad" : "" }, stand.reference_due_date || "–")],
      [t("admin.refUncertainty"), `±${fmt(stand.reference_uncertainty_deg, 3)}°`],
      [t("admin.traceability"), stand.traceability || "–"],
    ];
    main.replaceChildren(h("section", { class: "stand-page" },
      h("a", { href: "#/runs", class: "back" }, `← ${t("runs.title")}`),
      h("div", { class: "row between wrap" },
        h("div", { class: "row" }, h("h2", { id: "stand-name" }, stand.name), h("span", { class: "muted mono" }, stand.id), status),
        canAck && (trend.out_of_control || trend.points.length)
          ? h("div", { class: "row wrap" },
            trend.out_of_control ? h("button", { type: "button", class: "primary", id: "acknowledge", onclick: () => acknowledge(false) }, t("health.acknowledge")) : null,
            h("button", { type: "button", id: "rebaseline", onclick: () => acknowledge(true) }, t("health.rebaseline")))
          : null),
      warning,
      h("div", { class: "card" }, h("dl", { class: "facts wide" }, ...facts.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]))),
      h("h3", {}, t("health.title")),
      h("p", { class: "muted" }, t("health.rule")),
      h("div", { class: "charts", id: "trend-charts" },
        ...METRICS.map(([key, label, digits]) => h("div", { class: "card" }, trendChart(trend.points, trend.limits, key, t(label), digits)))),
      h("h3", {}, t("health.acks")),
      trend.acknowledgements.length ? h("div", { class: "table-wrap" }, h("table", { class: "table compact" },
        h("thead", {}, h("tr", {}, ...["audit.at", "audit.user", "runs.run", "dialog.reason"].map((k) => h("th", {}, t(k))))),
        h("tbody", {}, ...trend.acknowledgements.slice().reverse().map((a) => h("tr", {},
          h("td", {}, fmtTime(a.at)), h("td", {}, a.by), h("td", {}, a.run_id ?? "–"),
          h("td", {}, `${a.reason}${a.rebaseline ? ` (${t("health.rebaseline")})` : ""}`))))))
        : h("p", { class: "muted" }, "–"),
      h("h3", {}, t("stand.references")),
      h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "reference-history" },
        h("thead", {}, h("tr", {}, ...["admin.refCertificate", "admin.refDue", "admin.refUncertainty", "admin.traceability", "stand.recorded"]
          .map((k) => h("th", {}, t(k))))),
        h("tbody", {}, ...references.map((r, i) => h("tr", { class: i === 0 ? "current" : "" },
          h("td", { class: "mono" }, `#${r.id} ${r.reference_certificate || "–"}${i === 0 ? ` (${t("stand.inForce")})` : ""}`),
          h("td", {}, r.reference_due_date || "–"), h("td", {}, `±${fmt(r.reference_uncertainty_deg, 3)}°`),
          h("td", {}, r.traceability || "–"), h("td", {}, `${fmtTime(r.recorded_at)}${r.recorded_by ? ` · ${r.recorded_by}` : ""}`))))))));

    async function acknowledge(rebaseline) {
      const reason = await askReason(rebaseline ? t("health.rebaselineTitle") : t("health.ackTitle"));
      if (!reason) return;
      try {
        await api(`/stands/${encodeURIComponent(id)}/trend/acknowledge`, { method: "POST", body: { reason, rebaseline } });
        toast(t("health.acked"));
        load();
      } catch (error) { toast(error.message, true); }
    }
  }
  load();
  return () => {};
}

/** A note for the run page: empty, or "out of control" with the broken rules when this run's point on the
 *  stand's health chart breaks a rule (filled in when the trend arrives). */
export function runHealthNote(standId, runId) {
  const note = h("div", { class: "run-health", id: "run-health", hidden: true });
  api(`/stands/${encodeURIComponent(standId)}/trend`).then((trend) => {
    const point = trend.points.find((p) => p.run_id === Number(runId));
    if (!point || !point.out_of_control) return;
    note.className = "warn-box run-health";
    note.replaceChildren(h("strong", {}, `${t("health.ooc")}: `), point.rules.join(", "), " · ",
      h("a", { href: `#/stand/${standId}` }, t("health.title")));
    note.hidden = false;
  }).catch(() => {});
  return note;
}

/** Lines for an operator's stand card (a GET /api/stands/status item): the last result and when, and a link
 *  to the stand's health page when its chart is out of control. */
export function standCardHealth(status) {
  return h("div", { class: "stand-health" },
    h("p", { class: "muted last-run" }, `${t("stand.lastRun")}: `, lastRunText(status.last_run)),
    status.out_of_control ? h("p", { class: "bad" }, h("a", { href: `#/stand/${status.stand_id}`, class: "bad" },
      `${t("health.ooc")} · ${t("health.title")}`)) : null);
}
