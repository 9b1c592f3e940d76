// Fig. 4-style error plots in inline SVG, from a certificate's verification points:
// a) inclination error against stand inclination, b) toolface error against stand toolface,
// with the decision rule's limits as dashed lines. No chart library: two scatter panels.

import { svg, h } from "./dom.js";
import { t } from "./i18n.js";

const W = 420, H = 260, M = { left: 56, right: 14, top: 28, bottom: 42 };

function niceStep(span) {
  const raw = span / 4;
  const power = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 2.5, 5, 10].map((m) => m * power).find((s) => s >= raw) || raw;
}

function panel({ title, xLabel, xRange, xTicks, points, limit }) {
  const ys = points.map((p) => Math.abs(p.y));
  const span = Math.max(limit ? limit * 1.3 : 0, ...ys.map((y) => y * 1.15), 0.01);
  const x = (v) => M.left + ((v - xRange[0]) / (xRange[1] - xRange[0])) * (W - M.left - M.right);
  const y = (v) => M.top + ((span - v) / (2 * span)) * (H - M.top - M.bottom);
  const step = niceStep(2 * span);
  const yTicks = [];
  for (let v = -Math.floor(span / step) * step; v <= span + 1e-12; v += step) yTicks.push(v);
  const digits = step < 0.01 ? 3 : step < 0.1 ? 2 : 1;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, class: "plot", role: "img", "aria-label": title });
  root.append(svg("text", { x: M.left, y: 18, class: "plot-title" }, title));
  for (const v of yTicks) {
    root.append(svg("line", { x1: M.left, x2: W - M.right, y1: y(v), y2: y(v), class: v === 0 ? "axis0" : "grid" }));
    root.append(svg("text", { x: M.left - 6, y: y(v) + 4, class: "tick", "text-anchor": "end" }, v.toFixed(digits)));
  }
  for (const v of xTicks) {
    root.append(svg("line", { x1: x(v), x2: x(v), y1: M.top, y2: H - M.bottom, class: "grid" }));
    root.append(svg("text", { x: x(v), y: H - M.bottom + 16, class: "tick", "text-anchor": "middle" }, v));
  }
  if (limit) {
    for (const sign of [1, -1]) {
      root.append(svg("line", { x1: M.left, x2: W - M.right, y1: y(sign * limit), y2: y(sign * limit), class: "limit" }));
    }
    root.append(svg("text", { x: W - M.right - 2, y: y(limit) - 4, class: "tick limit-label", "text-anchor": "end" },
      `${t("plot.limit")} ±${limit}°`));
  }
  for (const p of points) {
    const dot = svg("circle", { cx: x(p.x), cy: y(p.y), r: 4, class: Math.abs(p.y) > (limit || Infinity) ? "dot over" : "dot" });
    dot.append(svg("title", {}, `${p.x}°: ${p.y.toFixed(4)}°`));
    root.append(dot);
  }
  root.append(svg("rect", { x: M.left, y: M.top, width: W - M.left - M.right, height: H - M.top - M.bottom, class: "frame" }));
  root.append(svg("text", { x: (M.left + W - M.right) / 2, y: H - 6, class: "axis-label", "text-anchor": "middle" }, xLabel));
  root.append(svg("text", { x: 14, y: (M.top + H - M.bottom) / 2, class: "axis-label", "text-anchor": "middle",
    transform: `rotate(-90 14 ${(M.top + H - M.bottom) / 2})` }, t("plot.error")));
  return root;
}

/** The two panels for a certificate's `verification` record (or a note when it has none). */
export function errorPlots(verification) {
  const points = (verification && verification.points) || [];
  if (!points.length) return h("p", { class: "muted" }, t("plot.none"));
  const rule = verification.decision_rule || {};
  const inclination = points.filter((p) => p.inclination_error_deg !== null)
    .map((p) => ({ x: p.inclination_deg, y: p.inclination_error_deg }));
  const toolface = points.filter((p) => p.toolface_error_deg !== null && p.toolface_error_deg !== undefined)
    .map((p) => ({ x: p.toolface_deg, y: p.toolface_error_deg }));
  return h("div", { class: "plots" },
    panel({ title: t("plot.inclination"), xLabel: t("plot.xInclination"), xRange: [-90, 90],
      xTicks: [-90, -60, -30, 0, 30, 60, 90], points: inclination, limit: rule.max_inclination_error_deg }),
    panel({ title: t("plot.toolface"), xLabel: t("plot.xToolface"), xRange: [0, 360],
      xTicks: [0, 90, 180, 270, 360], points: toolface, limit: rule.max_toolface_error_deg }));
}
