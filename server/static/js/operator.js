// The operator view: a card per stand with its live state, and the start form whose probe
// serial field takes a barcode scanner's input (a scanner types fast and ends with Enter).

import { api } from "./api.js";
import { h, fmt } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate, session } from "./app.js";
import { standCardHealth } from "./stand.js";

const POLL_MS = 2000;
const SCAN_MAX_GAP_MS = 40;  // keystrokes closer than this come from a scanner, not a hand

function stateBadge(state) {
  return h("span", { class: `badge state-${state}` }, t(`state.${state}`));
}

function angles(a) {
  if (!a || a.inclination_deg === null || a.inclination_deg === undefined) return "–";
  return `${fmt(a.inclination_deg, 2)}° / ${fmt(a.toolface_deg, 2)}°`;
}

function standCard(status, onSelect) {
  const run = status.run;
  const progress = run && run.poses_total ? Math.round((100 * run.poses_done) / run.poses_total) : 0;
  const card = h("article", { class: `card stand-card state-${status.state}`, dataset: { stand: status.stand_id } },
    h("header", { class: "row between" },
      h("div", {}, h("h3", {}, status.name), h("div", { class: "muted mono" }, status.stand_id)),
      stateBadge(status.state)),
    h("dl", { class: "facts" },
      h("dt", {}, t("stand.probe")), h("dd", { class: "mono probe-hint" }, status.probe_serial_hint || (run && run.probe_serial) || "–"),
      h("dt", {}, t("stand.angles")), h("dd", { class: "mono" }, angles(status.angles)),
      h("dt", {}, t("stand.due")), h("dd", { class: status.overdue ? "bad" : "" }, status.reference_due_date || "–")),
    run ? h("div", { class: "progress", title: `${run.poses_done}/${run.poses_total}` },
      h("div", { class: "bar", style: `width:${progress}%` })) : null,
    run ? h("p", { class: "muted" }, `${t("run.probe")} ${run.probe_serial} · ${run.operator} · ${run.poses_done}/${run.poses_total ?? "?"}`) : null,
    status.overdue ? h("p", { class: "bad" }, t("stand.overdue")) : null,
    standCardHealth(status),  // last result, when, and out of control (stand.js)
    status.reachable === false ? h("p", { class: "bad" }, `${t("stand.unreachable")}: ${status.error || ""}`) : null,
    h("div", { class: "row end" },
      status.active_run_id
        ? h("a", { class: "button primary", href: `#/run/${status.active_run_id}` }, t("stand.watch"))
        : h("button", { type: "button", class: "ghost", disabled: status.overdue || status.reachable === false,
          onclick: () => onSelect(status) }, t("stand.select"))));
  return card;
}

/** Tell a scanner's burst from typing: the gaps between the last keystrokes before Enter. */
function scannerWatcher(input, onScan) {
  let times = [];
  input.addEventListener("keydown", (event) => {
    const now = performance.now();
    if (event.key === "Enter") {
      const gaps = times.slice(1).map((time, i) => time - times[i]);
      const scanned = gaps.length >= 3 && gaps.every((gap) => gap < SCAN_MAX_GAP_MS);
      times = [];
      if (scanned) onScan();
      return;
    }
    if (event.key.length === 1) times.push(now);
    if (times.length > 64) times.shift();
  });
}

export function operatorView(main) {
  const me = session().me;
  let statuses = [];
  let timer = null;
  let sequences = [];

  const standSelect = h("select", { id: "stand", name: "stand", required: true });
  const serial = h("input", { id: "serial", name: "serial", required: true, autocomplete: "off", spellcheck: "false",
    inputmode: "text", maxlength: "64", class: "serial", placeholder: "SIM00001" });
  const scannedBadge = h("span", { class: "badge scanned", hidden: true }, t("start.scanned"));
  const hint = h("div", { class: "hint-row" });
  const sequenceSelect = h("select", { id: "sequence", name: "sequence" });
  const operator = h("input", { id: "operator", name: "operator", value: me.name, maxlength: "100" });
  const submit = h("button", { type: "submit", class: "primary big", id: "start" }, t("start.submit"));
  const canRun = me.permissions.includes("run");

  const form = h("form", { class: "card start-form", id: "start-form" },
    h("h2", {}, t("start.title")),
    h("label", {}, h("span", {}, t("start.stand")), standSelect),
    h("label", {}, h("span", {}, t("start.serial"), " ", scannedBadge), serial,
      h("small", { class: "muted" }, t("start.serialHint"))),
    hint,
    h("label", {}, h("span", {}, t("start.sequence")), sequenceSelect),
    h("label", {}, h("span", {}, t("start.operator")), operator),
    submit);
  if (!canRun) for (const el of form.querySelectorAll("input, select, button")) el.disabled = true;

  const cards = h("div", { class: "cards", id: "stand-cards" });
  main.replaceChildren(h("section", { class: "operator" }, form,
    h("section", {}, h("h2", {}, t("stands.title")), cards)));

  function selectStand(status) {
    standSelect.value = status.stand_id;
    renderHint();
    serial.focus();
  }

  function renderHint() {
    const status = statuses.find((s) => s.stand_id === standSelect.value);
    hint.replaceChildren();
    if (status && status.probe_serial_hint) {
      hint.append(h("span", { class: "muted" }, `${t("stand.probe")}: `),
        h("button", { type: "button", class: "chip mono", id: "use-hint",
          onclick: () => { serial.value = status.probe_serial_hint; serial.focus(); } },
        `${t("start.useHint")} ${status.probe_serial_hint}`));
    }
  }

  function renderStands() {
    const chosen = standSelect.value;
    standSelect.replaceChildren(...statuses.map((s) => h("option", {
      value: s.stand_id, disabled: Boolean(s.active_run_id) || s.overdue || s.reachable === false,
    }, `${s.name}${s.active_run_id ? ` · ${t(`state.${s.state}`)}` : ""}`)));
    const free = statuses.filter((s) => !s.active_run_id && !s.overdue && s.reachable !== false);
    if (statuses.some((s) => s.stand_id === chosen && !s.active_run_id)) standSelect.value = chosen;
    else if (free.length) standSelect.value = free[0].stand_id;
    cards.replaceChildren(...statuses.map((s) => standCard(s, selectStand)));
    renderHint();
  }

  async function poll() {
    try {
      statuses = await api("/stands/status");
      renderStands();
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
    }
    timer = setTimeout(poll, POLL_MS);
  }

  async function start(event) {
    event?.preventDefault();
    if (!standSelect.value) { standSelect.focus(); return; }
    if (!serial.value.trim()) { serial.focus(); return; }
    submit.disabled = true;
    try {
      const run = await api("/runs", { method: "POST", body: {
        stand_id: standSelect.value, probe_serial: serial.value.trim(),
        sequence: sequenceSelect.value || "yan2017-36", operator: operator.value.trim() || null } });
      toast(`${t("msg.started")}: #${run.id}`);
      navigate(`#/run/${run.id}`);
    } catch (error) {
      toast(error.message, true);
      serial.select();
    } finally {
      submit.disabled = false;
    }
  }

  form.addEventListener("submit", start);
  standSelect.addEventListener("change", renderHint);
  scannerWatcher(serial, () => { scannedBadge.hidden = false; });
  serial.addEventListener("input", () => { scannedBadge.hidden = true; });

  // A scanner types into whatever has focus: send stray keystrokes to the serial field.
  function redirectKeys(event) {
    const target = event.target;
    if (!canRun || event.ctrlKey || event.metaKey || event.altKey || event.key.length !== 1) return;
    if (target.closest && target.closest("input, select, textarea, dialog")) return;
    serial.focus();
  }
  document.addEventListener("keydown", redirectKeys, true);

  api("/sequences?purpose=calibration").then((found) => {
    sequences = found;
    sequenceSelect.replaceChildren(...sequences.map((s) => h("option", { value: s.name }, `${s.name} (${s.poses})`)));
    if (sequences.some((s) => s.name === "yan2017-36")) sequenceSelect.value = "yan2017-36";
  }).catch(() => {});
  poll();
  serial.focus();

  return () => { clearTimeout(timer); document.removeEventListener("keydown", redirectKeys, true); };
}
