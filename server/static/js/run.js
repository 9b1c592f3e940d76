// The run view: the sequence's poses as a live grid (done, current, to come) with stand angles,
// readings and ETA; pause, resume, abort; at the end PASS or FAIL with the error plots.
// It follows /api/runs/{id}/events: the journal replayed from the start, then live.

import { api } from "./api.js";
import { h, fmt, fmtDuration } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate, session } from "./app.js";
import { errorPlots } from "./plots.js";
import { runHealthNote } from "./stand.js";

const TERMINAL = ["completed", "failed", "aborted"];

export function runView(main, runId) {
  let source = null;
  let run = null;
  let state = null;
  let current = null;
  const tiles = new Map();
  const canRun = session().me.permissions.includes("run");

  const title = h("h2", {}, `${t("run.title")} #${runId}`);
  const badge = h("span", { class: "badge" });
  const facts = h("p", { class: "muted" });
  const counter = h("strong", { id: "pose-counter" }, "0");
  const eta = h("span", { id: "eta" }, "–");
  const bar = h("div", { class: "bar" });
  const reason = h("p", { class: "reason", hidden: true });
  const pauseButton = h("button", { type: "button", class: "big", id: "pause", onclick: () => command("pause") }, t("run.pause"));
  const resumeButton = h("button", { type: "button", class: "big primary", id: "resume", onclick: () => command("resume") }, t("run.resume"));
  const abortButton = h("button", { type: "button", class: "big danger", id: "abort", onclick: abort }, t("run.abort"));
  const currentPanel = h("div", { class: "card current", id: "current-pose" });
  const grid = h("div", { class: "pose-groups", id: "pose-grid" });
  const outcome = h("section", { id: "outcome", hidden: true });

  main.replaceChildren(h("section", { class: "run" },
    h("div", { class: "row between wrap" },
      h("div", {}, h("a", { href: "#/operator", class: "back" }, `← ${t("run.back")}`), h("div", { class: "row" }, title, badge), facts),
      h("div", { class: "row controls" }, pauseButton, resumeButton, abortButton)),
    reason,
    outcome,
    h("div", { class: "card progress-card" },
      h("div", { class: "row between" },
        h("span", {}, `${t("run.poses")}: `, counter, " / ", h("span", { id: "pose-total" }, "–")),
        h("span", {}, `${t("run.eta")}: `, eta)),
      h("div", { class: "progress thick" }, bar),
      h("div", { class: "legend" }, ...["done", "current", "todo"].map((k) => h("span", { class: `key key-${k}` }, t(`run.legend.${k}`))))),
    currentPanel,
    grid));

  function setState(next, why) {
    state = next;
    badge.className = `badge state-${next}`;
    badge.textContent = t(`state.${next}`);
    badge.id = "run-state";
    const terminal = TERMINAL.includes(next);
    pauseButton.hidden = !canRun || terminal || next === "paused";
    resumeButton.hidden = !canRun || !["paused", "suspended"].includes(next);
    abortButton.hidden = !canRun || terminal;
    reason.hidden = !why || next === "completed";
    reason.textContent = why ? `${t("run.reason")}: ${why}` : "";
    reason.className = `reason ${["failed", "aborted", "suspended"].includes(next) ? "bad" : ""}`;
  }

  function renderPlan(plan) {
    const groups = new Map();
    for (const pose of plan) {
      if (!groups.has(pose.phase)) groups.set(pose.phase, []);
      groups.get(pose.phase).push(pose);
    }
    grid.replaceChildren();
    for (const [phase, poses] of groups) {
      const label = phase === "calibration" ? t("run.phase.calibration") : `${t("run.phase.verification")} · ${phase}`;
      const tileList = poses.map((pose) => {
        const tile = h("div", { class: "tile todo", dataset: { index: pose.index } },
          h("div", { class: "tile-head" }, h("span", { class: "pos" }, `#${pose.position}`),
            h("span", { class: "cmd mono" }, `${fmt(pose.inclination_deg, 0)}° / ${fmt(pose.toolface_deg, 0)}°`)),
          h("div", { class: "tile-body mono" }));
        tiles.set(pose.index, tile);
        return tile;
      });
      grid.append(h("section", { class: "pose-group" }, h("h3", {}, `${label} (${poses.length})`),
        h("div", { class: "tiles" }, tileList)));
    }
    document.getElementById("pose-total").textContent = String(plan.length);
  }

  function markDone(reading) {
    const tile = tiles.get(reading.pose_index);
    if (!tile) return;
    tile.className = "tile done";
    tile.querySelector(".tile-body").replaceChildren(
      h("div", {}, `${fmt(reading.stand_inclination_deg, 2)}° / ${fmt(reading.stand_toolface_deg, 2)}°`),
      h("div", { class: "muted" }, `${fmt(reading.ax, 4)} ${fmt(reading.ay, 4)} ${fmt(reading.az, 4)}`));
    const done = [...tiles.values()].filter((el) => el.classList.contains("done")).length;
    counter.textContent = String(done);
    bar.style.width = `${(100 * done) / Math.max(1, tiles.size)}%`;
  }

  function showProgress(event) {
    if (current !== null && current !== event.pose_index) {
      const previous = tiles.get(current);
      if (previous && previous.classList.contains("current")) previous.className = "tile todo";
    }
    current = event.pose_index;
    const tile = tiles.get(event.pose_index);
    if (tile && !tile.classList.contains("done")) tile.className = "tile current";
    if (event.eta_s !== null && event.eta_s !== undefined) eta.textContent = fmtDuration(event.eta_s);
    const standAngles = event.stand_inclination_deg !== undefined
      ? `${fmt(event.stand_inclination_deg, 3)}° / ${fmt(event.stand_toolface_deg, 3)}°` : "–";
    currentPanel.replaceChildren(
      h("div", { class: "row between" }, h("h3", {}, `${t("run.current")}: #${event.position}`),
        h("span", { class: `badge stage-${event.stage}` }, t(`run.stage.${event.stage}`))),
      h("dl", { class: "facts wide" },
        h("dt", {}, t("run.commanded")), h("dd", { class: "mono" }, `${fmt(event.inclination_deg, 1)}° / ${fmt(event.toolface_deg, 1)}°`),
        h("dt", {}, t("run.stand")), h("dd", { class: "mono" }, standAngles),
        h("dt", {}, t("run.reading")), h("dd", { class: "mono" },
          event.ax !== undefined ? `${fmt(event.ax, 5)}  ${fmt(event.ay, 5)}  ${fmt(event.az, 5)}` : "–")));
  }

  async function showOutcome(end) {
    if (current !== null) {
      const tile = tiles.get(current);
      if (tile && tile.classList.contains("current")) tile.className = "tile todo";
    }
    eta.textContent = "–";
    currentPanel.hidden = true;
    if (end.state !== "completed") return;
    const passed = end.result === "pass";
    outcome.hidden = false;
    outcome.replaceChildren(h("div", { class: `verdict ${passed ? "pass" : "fail"}`, id: "verdict" },
      h("span", { class: "verdict-word" }, passed ? t("run.pass") : t("run.fail")),
      end.number ? h("a", { class: "button", href: `#/certificate/${end.certificate_id}`, id: "certificate-link" },
        `${t("run.openCertificate")} ${end.number}`) : null));
    if (end.certificate_id) {
      try {
        const certificate = await api(`/certificates/${end.certificate_id}`);
        const verification = certificate.certificate.verification;
        const inc = verification?.inclination_error_deg, tf = verification?.toolface_error_deg;
        outcome.append(h("div", { class: "card" },
          verification ? h("p", { class: "muted" },
            `${t("run.maxError")}: ${t("qa.inclination")} ${fmt(inc?.max_abs, 3)}°, ${t("qa.toolface")} ${fmt(tf?.max_abs, 3)}°`) : null,
          errorPlots(verification)));
      } catch (error) {
        toast(error.message, true);
      }
    }
  }

  function follow() {
    source = new EventSource(`/api/runs/${runId}/events`);
    source.addEventListener("state", (e) => { const d = JSON.parse(e.data); setState(d.state, d.reason); });
    source.addEventListener("reading", (e) => markDone(JSON.parse(e.data)));
    source.addEventListener("progress", (e) => showProgress(JSON.parse(e.data)));
    source.addEventListener("retry", (e) => { reason.hidden = false; reason.textContent = JSON.parse(e.data).reason; });
    source.addEventListener("end", (e) => { source.close(); const d = JSON.parse(e.data); setState(d.state, d.reason); showOutcome(d); });
    source.onerror = () => { if (source.readyState === EventSource.CONNECTING) toast(t("msg.connectionLost")); };
  }

  async function command(action) {
    try {
      const result = await api(`/runs/${runId}/${action}`, { method: "POST" });
      toast(`${t(`run.${action}`)}: ${result.state}`);
    } catch (error) {
      toast(error.message, true);
    }
  }

  function abort() {
    if (window.confirm(t("run.abortConfirm"))) command("abort");
  }

  api(`/runs/${runId}`).then((data) => {
    run = data;
    facts.textContent = `${run.stand_id} · ${t("run.probe")} ${run.probe_serial} · ${run.sequence_name} · ${t("run.operator")} ${run.operator}`;
    facts.after(runHealthNote(run.stand_id, run.id));  // the QA workspace's health flag (stand.js)
    renderPlan(run.plan);
    setState(run.state, run.reason);
    follow();
  }).catch((error) => {
    if (error.status === 401) navigate("#/signin");
    else main.replaceChildren(h("p", { class: "bad" }, error.message));
  });

  return () => { if (source) source.close(); };
}
