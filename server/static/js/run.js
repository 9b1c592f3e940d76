// The run view: the sequence's poses as a live grid (done, current, to come) with the stand's live angles,
// readings and the time left; one right button per state (pause, resume, retry now) and abort with a
// reason; at the end the decision, apart from the run's state: PASS or FAIL, why, and what to do next.
// It follows /api/runs/{id}/events: the journal replayed from the start, then live.

import { api } from "./api.js";
import { h, fmt, fmtDuration, fmtTime } from "./dom.js";
import { lang, t } from "./i18n.js";
import { toast, navigate, session, askReason } from "./app.js";
import { errorPlots } from "./plots.js";
import { runHealthNote } from "./stand.js";

const TERMINAL = ["completed", "failed", "aborted"];
const QUANTITIES = ["inclination", "toolface", "azimuth"];

function phaseName(phase) {
  return phase === "calibration" ? t("phase.calibration") : t("phase.verification");
}

/** Where each pose of the plan sits in its phase: "Calibration 12 / 36", "Verification 3 / 18". */
function phaseCounters(plan) {
  const counts = { calibration: 0, verification: 0 };
  for (const pose of plan) counts[pose.phase === "calibration" ? "calibration" : "verification"] += 1;
  const seen = { calibration: 0, verification: 0 };
  const where = new Map();
  for (const pose of plan) {
    const kind = pose.phase === "calibration" ? "calibration" : "verification";
    seen[kind] += 1;
    where.set(pose.index, { kind, ordinal: seen[kind], count: counts[kind] });
  }
  return where;
}

/** Positions as short ranges: [1, 2, 3, 5, 7, 8] -> "#1–#3, #5, #7–#8". */
function ranges(positions) {
  const sorted = [...new Set(positions)].sort((a, b) => a - b);
  const parts = [];
  for (let i = 0; i < sorted.length; i += 1) {
    let j = i;
    while (j + 1 < sorted.length && sorted[j + 1] === sorted[j] + 1) j += 1;
    parts.push(j > i ? `#${sorted[i]}–#${sorted[j]}` : `#${sorted[i]}`);
    i = j;
  }
  return parts.join(", ");
}

/** The decision in words: which quantity exceeded which limit at which poses (verification record). */
function failureSentences(verification, verificationPoses) {
  const rule = verification?.decision_rule || {};
  const sentences = [];
  for (const quantity of QUANTITIES) {
    const limit = rule[`max_${quantity}_error_deg`];
    if (limit === undefined || limit === null) continue;
    const over = (verification.points || []).map((point, i) => ({ point, pose: verificationPoses[i] }))
      .filter(({ point }) => point[`${quantity}_error_deg`] !== null && point[`${quantity}_error_deg`] !== undefined
        && Math.abs(point[`${quantity}_error_deg`]) > limit);
    if (!over.length) continue;
    const worst = Math.max(...over.map(({ point }) => Math.abs(point[`${quantity}_error_deg`])));
    sentences.push(t("verdict.exceeded", { quantity: t(`quantity.${quantity}`), worst: fmt(worst, 3), limit: String(limit),
      count: over.length, poses: ranges(over.map(({ point }) => point.position)) }));
  }
  return sentences;
}

export function runView(main, runId) {
  let source = null;
  let run = null;
  let state = null;
  let where = new Map();
  let current = null;
  let remaining = { known: false, value: null, at: 0 };  // remaining_s: absent until the server sends it
  let retryAt = null;
  let stateReason = null;  // the current state's reason said for people, as its state event gave it
  let pausing = false;
  let ticker = null;
  const tiles = new Map();
  const canRun = session().me.permissions.includes("run");

  const title = h("h2", {}, t("run.titleId", { id: runId }));
  const stateBadge = h("span", { class: "badge", id: "run-state" });
  const decisionBadge = h("span", { class: "badge decision-none", id: "run-decision" }, t("decision.none"));
  const facts = h("p", { class: "muted facts-line" });
  const counter = h("strong", { id: "pose-counter" }, "0");
  const total = h("span", { id: "pose-total" }, "–");
  const timeLeft = h("span", { id: "time-left", hidden: true });
  const bar = h("div", { class: "bar" });
  const status = h("p", { class: "run-status", id: "run-status", role: "status", hidden: true });
  const pauseButton = h("button", { type: "button", class: "big primary", id: "pause", hidden: true, onclick: pause }, t("run.pause"));
  const resumeButton = h("button", { type: "button", class: "big primary", id: "resume", hidden: true, onclick: () => command("resume") }, t("run.resume"));
  const retryButton = h("button", { type: "button", class: "big primary", id: "retry", hidden: true, onclick: () => command("retry") }, t("run.retryNow"));
  const abortButton = h("button", { type: "button", class: "big danger", id: "abort", hidden: true, onclick: abort }, t("run.abort"));
  const currentPanel = h("div", { class: "current", id: "current-pose", hidden: true });
  const grid = h("div", { class: "pose-groups", id: "pose-grid" });
  const outcome = h("section", { id: "outcome", class: "outcome", hidden: true });
  const controls = h("div", { class: "row controls" }, pauseButton, resumeButton, retryButton, abortButton);
  // The live bar stays in view (sticky) while the page follows the current pose down the grid.
  const live = h("div", { class: "card live-bar", id: "live-bar" },
    h("div", { class: "row between wrap live-top" }, currentPanel, timeLeft, controls),
    h("div", { class: "row live-progress" }, h("span", { class: "nowrap" }, t("run.poses"), " ", counter, " / ", total),
      h("div", { class: "progress thick" }, bar)));
  const page = h("section", { class: "run" },
    h("div", { class: "run-head" },
      h("a", { href: "#/operator", class: "back" }, `← ${t("run.back")}`),
      h("div", { class: "row wrap" }, title,
        h("span", { class: "labelled" }, h("span", { class: "muted" }, t("run.stateLabel")), stateBadge),
        h("span", { class: "labelled" }, h("span", { class: "muted" }, t("run.decisionLabel")), decisionBadge)),
      facts),
    status,
    outcome,
    live,
    h("div", { class: "legend" }, ...["done", "current", "todo", "over"].map((k) => h("span", { class: `key key-${k}` }, t(`run.legend.${k}`)))),
    grid);
  main.replaceChildren(page);

  function renderControls() {
    const terminal = TERMINAL.includes(state);
    pauseButton.hidden = !canRun || terminal || !["queued", "running"].includes(state);
    pauseButton.disabled = pausing;
    pauseButton.textContent = pausing ? t("run.pausing") : t("run.pause");
    resumeButton.hidden = !canRun || state !== "paused";
    retryButton.hidden = !canRun || state !== "suspended";
    abortButton.hidden = !canRun || terminal || state === null;
  }

  function renderStatus() {
    let text = "";
    let kind = "";
    if (state === "paused") {
      text = t("run.statusPaused");
      kind = "warn";
    } else if (state === "suspended") {
      const reason = stateReason || "–";
      const seconds = retryAt === null ? null : Math.max(0, Math.ceil((retryAt - Date.now()) / 1000));
      text = seconds === null ? t("run.statusSuspended", { reason })
        : t("run.statusSuspendedRetry", { reason, seconds });
      kind = "warn";
    } else if (pausing && state === "running") {
      text = t("toast.pausing");
      kind = "warn";
    }
    status.hidden = !text;
    status.textContent = text;
    status.className = `run-status ${kind}`;
    // Time left: the server's remaining_s, counted down between its events; null while paused or suspended.
    if (TERMINAL.includes(state) || !remaining.known) {
      timeLeft.hidden = true;
    } else {
      timeLeft.hidden = false;
      if (remaining.value === null || remaining.value === undefined) {
        timeLeft.textContent = state === "paused" ? t("state.paused") : state === "suspended" ? t("state.suspended") : "";
        timeLeft.hidden = !["paused", "suspended"].includes(state);
      } else {
        const left = remaining.value - (Date.now() - remaining.at) / 1000;
        timeLeft.textContent = t("run.timeLeft", { time: fmtDuration(Math.max(0, left)) });
      }
    }
  }

  function setRemaining(data) {
    if (!data || !Object.prototype.hasOwnProperty.call(data, "remaining_s")) return;
    remaining = { known: true, value: data.remaining_s, at: Date.now() };
  }

  function setState(next, reasonMessage = null) {
    if (next === state) return;
    state = next;
    stateReason = reasonMessage;
    stateBadge.className = `badge state-${next}`;
    stateBadge.textContent = t(`state.${next}`);
    if (next !== "running") pausing = false;
    if (next === "suspended") {
      const options = run?.options || {};
      retryAt = Date.now() + (1000 * (options.retry_interval_s ?? 1)) / (options.time_scale || 1);
    } else {
      retryAt = null;
    }
    page.classList.toggle("is-terminal", TERMINAL.includes(next));
    renderControls();
    renderStatus();
    refresh();  // the time left comes with the run's record
  }

  async function refresh() {
    try {
      const data = await api(`/runs/${runId}`);
      run = { ...run, ...data };
      setRemaining(data);
      renderStatus();
    } catch { /* the stream goes on; the next state refreshes again */ }
  }

  function renderPlan(plan) {
    where = phaseCounters(plan);
    const groups = new Map();
    for (const pose of plan) {
      const kind = pose.phase === "calibration" ? "calibration" : "verification";
      if (!groups.has(kind)) groups.set(kind, []);
      groups.get(kind).push(pose);
    }
    grid.replaceChildren();
    for (const [kind, poses] of groups) {
      const tileList = poses.map((pose) => {
        const tile = h("div", { class: "tile todo", dataset: { index: pose.index, phase: kind } },
          h("div", { class: "tile-head" }, h("span", { class: "pos" }, `#${pose.position}`),
            h("span", { class: "cmd mono" }, `${fmt(pose.inclination_deg, 0)}° / ${fmt(pose.toolface_deg, 0)}°`)),
          h("div", { class: "tile-body mono" }),
          h("div", { class: "tile-error mono" }));
        tiles.set(pose.index, tile);
        return tile;
      });
      grid.append(h("section", { class: "pose-group", dataset: { phase: kind } },
        h("h3", {}, t("run.phaseCount", { phase: phaseName(kind), count: poses.length })),
        h("div", { class: "tiles" }, tileList)));
    }
    total.textContent = String(plan.length);
  }

  function setTileClass(tile, name) {
    tile.classList.remove("todo", "current", "done");
    tile.classList.add(name);
  }

  function markDone(reading) {
    const tile = tiles.get(reading.pose_index);
    if (!tile) return;
    setTileClass(tile, "done");
    tile.querySelector(".tile-body").replaceChildren(
      h("div", {}, `${fmt(reading.stand_inclination_deg, 2)}° / ${fmt(reading.stand_toolface_deg, 2)}°`),
      h("div", { class: "muted" }, `${fmt(reading.ax, 4)} ${fmt(reading.ay, 4)} ${fmt(reading.az, 4)}`));
    const done = [...tiles.values()].filter((el) => el.classList.contains("done")).length;
    counter.textContent = String(done);
    bar.style.width = `${(100 * done) / Math.max(1, tiles.size)}%`;
  }

  function showProgress(event) {
    setRemaining(event);
    if (current !== null && current !== event.pose_index) {
      const previous = tiles.get(current);
      if (previous && previous.classList.contains("current")) setTileClass(previous, "todo");
    }
    const moved = current !== event.pose_index;
    current = event.pose_index;
    grid.dataset.current = String(event.pose_index);
    const tile = tiles.get(event.pose_index);
    if (tile && !tile.classList.contains("done")) setTileClass(tile, "current");
    if (tile && moved) tile.scrollIntoView({ block: "center", inline: "nearest" });  // the page follows the pose
    const place = where.get(event.pose_index);
    const label = place ? t("run.currentOf", { phase: phaseName(place.kind), n: place.ordinal, count: place.count })
      : t("run.currentPosition", { position: event.position });
    const hasStand = event.stand_inclination_deg !== undefined && event.stand_inclination_deg !== null;
    currentPanel.hidden = false;
    currentPanel.replaceChildren(
      h("div", { class: "row wrap current-head" }, h("h3", { id: "current-label" }, label),
        h("span", { class: `badge stage-${event.stage}`, id: "current-stage" }, t(`run.stage.${event.stage}`))),
      h("dl", { class: "facts inline" },
        h("dt", {}, t("run.position")), h("dd", { class: "mono" }, `#${event.position}`),
        h("dt", {}, t("run.commanded")), h("dd", { class: "mono" }, `${fmt(event.inclination_deg, 1)}° / ${fmt(event.toolface_deg, 1)}°`),
        h("dt", {}, t("run.stand")), h("dd", { class: "mono", id: "live-angles" },
          hasStand ? `${fmt(event.stand_inclination_deg, 2)}° / ${fmt(event.stand_toolface_deg, 2)}°` : "–"),
        h("dt", {}, t("run.reading")), h("dd", { class: "mono" },
          event.ax !== undefined ? `${fmt(event.ax, 4)} ${fmt(event.ay, 4)} ${fmt(event.az, 4)}` : "–")));
    renderStatus();
  }

  function markVerification(verification) {
    const rule = verification?.decision_rule || {};
    const poses = run.plan.filter((pose) => pose.phase !== "calibration");
    (verification?.points || []).forEach((point, i) => {
      const tile = poses[i] && tiles.get(poses[i].index);
      if (!tile) return;
      const parts = [];
      let over = false;
      for (const quantity of QUANTITIES) {
        const error = point[`${quantity}_error_deg`];
        if (error === null || error === undefined) continue;
        const limit = rule[`max_${quantity}_error_deg`];
        const exceeded = limit !== undefined && limit !== null && Math.abs(error) > limit;
        over = over || exceeded;
        parts.push(h("div", { class: exceeded ? "exceeded" : "" },
          t("run.tileError", { symbol: t(`quantity.${quantity}.symbol`), error: fmt(error, 3) })));
      }
      tile.classList.add(over ? "over" : "within");
      tile.querySelector(".tile-error").replaceChildren(...parts);
    });
  }

  function nextSteps(passed) {
    // the procedure's own text (QA's), in the chosen language where the procedure gives one (pass_zh, fail_zh)
    const instructions = run?.instructions || null;
    const kind = passed ? "pass" : "fail";
    const text = instructions && (instructions[`${kind}_${lang()}`] || instructions[kind]);
    if (state === "completed" && text) return text;
    if (state === "completed") return passed ? t("verdict.nextPass") : t("verdict.nextFail");
    if (state === "awaiting_release") return t("verdict.nextAwaitingRelease");
    if (state === "rejected") return t("verdict.nextRejected");
    return state === "aborted" ? t("verdict.nextAborted") : t("verdict.nextFailed");
  }

  async function showOutcome(end) {
    if (current !== null) {
      const tile = tiles.get(current);
      if (tile && tile.classList.contains("current")) setTileClass(tile, "todo");
    }
    currentPanel.hidden = true;
    await refresh();
    const completed = end.state === "completed";
    const passed = completed && end.result === "pass";
    const failedDecision = completed && !passed;
    decisionBadge.className = `badge ${completed ? (passed ? "decision-pass" : "decision-fail") : "decision-none"}`;
    decisionBadge.textContent = completed ? (passed ? t("run.pass") : t("run.fail")) : t("decision.noDecision");
    page.classList.toggle("verdict-fail", failedDecision || end.state === "failed");
    page.classList.toggle("verdict-pass", passed);
    const why = h("div", { id: "verdict-why", class: "verdict-why" });
    const actions = h("div", { class: "row wrap verdict-actions" },
      canRun ? h("button", { type: "button", class: "primary big", id: "next-probe",
        onclick: () => navigate(`#/operator/${encodeURIComponent(run.stand_id)}`) }, t("run.nextProbe")) : null,
      end.number ? h("a", { class: "button big", href: `#/certificate/${end.certificate_id}`, id: "certificate-link" },
        t("run.openCertificateNumber", { number: end.number })) : null);
    outcome.hidden = false;
    const tone = passed ? "pass" : failedDecision || end.state === "failed" ? "fail" : "stopped";
    outcome.replaceChildren(h("div", { class: `verdict ${tone}`, id: "verdict" },
      h("div", { class: "verdict-main" },
        h("span", { class: "verdict-word" }, completed ? (passed ? t("run.pass") : t("run.fail")) : t(`state.${end.state}`)),
        why,
        h("p", { class: "next-steps", id: "next-steps" }, h("strong", {}, t("verdict.nextLabel")), " ", nextSteps(passed))),
      actions));
    if (!completed) {
      why.append(h("p", {}, run?.reason_message || ""));
    } else if (end.certificate_id) {
      try {
        const certificate = await api(`/certificates/${end.certificate_id}`);
        const verification = certificate.certificate.verification;
        markVerification(verification);
        if (failedDecision) {
          const sentences = failureSentences(verification, run.plan.filter((pose) => pose.phase !== "calibration"));
          why.append(...(sentences.length ? sentences : [t("verdict.fitFailed")]).map((text) => h("p", { class: "why-line" }, text)));
        } else {
          why.append(h("p", {}, t("verdict.within")));
        }
        const inc = verification?.inclination_error_deg, tf = verification?.toolface_error_deg;
        outcome.append(h("div", { class: "card" },
          verification ? h("p", { class: "muted" }, t("run.maxErrors", { inclination: fmt(inc?.max_abs, 3), toolface: fmt(tf?.max_abs, 3) })) : null,
          errorPlots(verification)));
      } catch (error) {
        toast(error.message, true);
      }
    }
    renderControls();
    renderStatus();
    if (canRun) document.getElementById("next-probe")?.focus({ preventScroll: true });
    outcome.scrollIntoView({ block: "start" });
  }

  function follow() {
    source = new EventSource(`/api/runs/${runId}/events?lang=${lang()}`);  // reason_message in the chosen language
    source.addEventListener("state", (e) => { const d = JSON.parse(e.data); setState(d.state, d.reason_message); });
    source.addEventListener("reading", (e) => markDone(JSON.parse(e.data)));
    source.addEventListener("progress", (e) => showProgress(JSON.parse(e.data)));
    source.addEventListener("retry", (e) => {
      const data = JSON.parse(e.data);
      if (data.retry_in_s !== undefined && data.retry_in_s !== null) retryAt = Date.now() + 1000 * data.retry_in_s;
      renderStatus();
    });
    source.addEventListener("end", (e) => { source.close(); const d = JSON.parse(e.data); setState(d.state); showOutcome(d); });
    source.onerror = () => { if (source.readyState === EventSource.CONNECTING) toast(t("msg.connectionLost")); };
  }

  async function command(action) {
    const path = action === "retry" ? "resume" : action;
    try {
      await api(`/runs/${runId}/${path}`, { method: "POST" });
      toast(t(`toast.${action}`));
      return true;
    } catch (error) {
      toast(error.message, true);
      return false;
    }
  }

  async function pause() {
    pausing = true;
    renderControls();
    renderStatus();
    if (!(await command("pause"))) { pausing = false; renderControls(); renderStatus(); }
  }

  async function abort() {
    const reason = await askReason(t("run.abortTitle", { id: runId }),
      { message: t("run.abortMessage"), confirm: t("run.abortButton"), danger: true });
    if (!reason) return;
    try {
      await api(`/runs/${runId}/abort`, { method: "POST", body: { reason } });
      toast(t("toast.abort"));
    } catch (error) {
      toast(error.message, true);
    }
  }

  api(`/runs/${runId}`).then((data) => {
    run = data;
    setRemaining(data);
    facts.textContent = t("run.facts", { stand: run.stand_id, probe: run.probe_serial, sequence: run.sequence_name,
      operator: run.operator, started: fmtTime(run.created_at) });
    facts.after(runHealthNote(run.stand_id, run.id));  // the QA workspace's health flag (stand.js)
    renderPlan(run.plan);
    setState(run.state, run.reason_message);
    follow();
    ticker = setInterval(renderStatus, 1000);
  }).catch((error) => {
    if (error.status === 401) navigate("#/signin");
    else main.replaceChildren(h("p", { class: "bad" }, error.message));
  });

  return () => { if (source) source.close(); clearInterval(ticker); };
}
