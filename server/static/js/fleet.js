// The fleet view (#/fleet): a probe model's bias, scale and misalignment coefficients over its valid
// certificates (GET /api/fleet), one strip per coefficient with the median, outliers (|modified z| > 3.5) red.

import { api, query } from "./api.js";
import { h, svg } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate } from "./app.js";

function strip(name, stats, numbers) {
  const W = 520, H = 46, L = 60, R = 12;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, class: "chart strip", role: "img", "aria-label": name, "data-coefficient": name });
  root.append(svg("text", { x: 4, y: 27, class: "title" }, name));
  if (!stats.count) return root;
  const span = stats.max - stats.min || Math.abs(stats.median) || 1;
  const lo = stats.min - span * 0.05, hi = stats.max + span * 0.05;
  const x = (v) => L + ((v - lo) / (hi - lo)) * (W - L - R);
  root.append(svg("line", { x1: L, x2: W - R, y1: 24, y2: 24, class: "grid" }));
  root.append(svg("line", { x1: x(stats.median), x2: x(stats.median), y1: 8, y2: 40, class: "center" }));
  for (const point of stats.values) {
    root.append(svg("circle", { cx: x(point.value), cy: 24, r: point.outlier ? 5 : 3.5, class: `pt ${point.outlier ? "ooc" : ""}` },
      svg("title", {}, `${numbers.get(point.certificate_id)} · ${point.value.toExponential(4)} · z ${point.z.toFixed(1)}`)));
  }
  root.append(svg("text", { x: L, y: H - 1 }, stats.min.toExponential(2)));
  root.append(svg("text", { x: W - R, y: H - 1, "text-anchor": "end" }, stats.max.toExponential(2)));
  return root;
}

export function fleetView(main, model) {
  main.replaceChildren(h("p", { class: "muted" }, "…"));
  api(`/fleet${query({ model: model || "" })}`).then((fleet) => {
    if (!fleet.model) {
      main.replaceChildren(h("section", {}, h("h2", {}, t("fleet.title")), h("p", { class: "muted", id: "fleet-empty" }, t("fleet.none"))));
      return;
    }
    const numbers = new Map(fleet.certificates.map((c) => [c.id, c.number]));
    const select = h("select", { id: "fleet-model", onchange: () => navigate(`#/fleet/${encodeURIComponent(select.value)}`) },
      ...fleet.models.map((m) => h("option", { value: m.model }, `${m.model === "unknown" ? t("fleet.unknown") : m.model} (${m.certificates})`)));
    select.value = fleet.model;
    const outliers = Object.entries(fleet.coefficients).flatMap(([name, stats]) =>
      stats.values.filter((v) => v.outlier).map((v) => ({ name, ...v })));
    main.replaceChildren(h("section", { id: "fleet" },
      h("div", { class: "row between wrap" }, h("h2", {}, t("fleet.title")),
        h("label", {}, h("span", {}, t("fleet.model")), select)),
      h("p", { class: "muted" }, `${fleet.certificates.length} ${t("fleet.certificates")} · ${t("fleet.rule")}`),
      h("div", { class: "charts" }, ...Object.entries(fleet.groups).map(([group, names]) => h("div", { class: "card" },
        h("h3", {}, t(`fleet.${group}`)), ...names.map((name) => strip(name, fleet.coefficients[name], numbers))))),
      h("h3", {}, t("fleet.outliers")),
      outliers.length ? h("div", { class: "table-wrap" }, h("table", { class: "table compact", id: "fleet-outliers" },
        h("thead", {}, h("tr", {}, ...["qa.number", "fleet.coefficient", "fleet.value", "fleet.z"].map((k) => h("th", {}, t(k))))),
        h("tbody", {}, ...outliers.map((o) => h("tr", {},
          h("td", {}, h("a", { href: `#/certificate/${o.certificate_id}`, class: "mono" }, numbers.get(o.certificate_id))),
          h("td", { class: "mono" }, o.name), h("td", { class: "mono" }, o.value.toExponential(5)), h("td", {}, o.z.toFixed(1)))))))
        : h("p", { class: "muted", id: "fleet-no-outliers" }, t("fleet.noOutliers"))));
  }).catch((error) => {
    if (error.status === 401) navigate("#/signin");
    else { toast(error.message, true); main.replaceChildren(h("p", { class: "bad" }, error.message)); }
  });
  return () => {};
}
