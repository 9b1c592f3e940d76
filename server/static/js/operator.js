// The operator view: a card per stand with its live state, and the start form whose probe serial field
// takes a barcode scanner's input (a scanner types fast and ends with Enter).
//
// The form is stable: the chosen stand changes only when the operator changes it (the select, a card's
// button, or "Next probe" on a run's page, which comes back as #/operator/STAND). If the chosen stand
// becomes busy, overdue or unreachable, the form says so and Start is disabled; nothing switches.

import { api } from "./api.js";
import { h, fmt, fmtDate } from "./dom.js";
import { t } from "./i18n.js";
import { toast, navigate, session } from "./app.js";
import { standCardHealth } from "./stand.js";
import { procedureDescription } from "./procedure.js";

const POLL_MS = 2000;
const SCAN_MAX_GAP_MS = 40;  // keystrokes closer than this come from a scanner, not a hand
const SERIAL_MAX_LENGTH = 64;
const DEFAULT_PROCEDURE = "yan2017-production";
const STAND_KEY = "rig.stand";  // this terminal's stand, remembered across visits
const CONTROL_CHARACTERS = /[\u0000-\u001f\u007f-\u009f]/;
// The procedure last chosen on this page: the form is made again when the language changes, and keeps it.
let chosenProcedure = null;

function stateBadge(state) {
  return h("span", { class: `badge state-${state}` }, t(`state.${state}`));
}

function angles(a) {
  if (!a || a.inclination_deg === null || a.inclination_deg === undefined) return "–";
  return `${fmt(a.inclination_deg, 2)}° / ${fmt(a.toolface_deg, 2)}°`;
}

/** Why a run cannot start on this stand now, in words (null when it can). */
function standProblem(status) {
  if (!status) return null;
  if (status.active_run_id) {
    return t("start.standBusy", { stand: status.name, run: status.active_run_id, operator: status.run?.operator || "–" });
  }
  if (status.overdue) return t("start.standOverdue", { stand: status.name, date: fmtDate(status.reference_due_date) });
  if (status.reachable === false) return t("stand.unreachableHint", { stand: status.name });
  return null;
}

/** What is wrong with a serial as typed or scanned (null: nothing, or still empty). */
export function serialProblem(value) {
  const serial = value.trim();
  if (serial.length > SERIAL_MAX_LENGTH) return t("start.serialTooLong", { length: serial.length });
  if (CONTROL_CHARACTERS.test(serial)) return t("start.serialControl");
  return null;
}

function standCard(status, chosen, canRun, onSelect) {
  const run = status.run;
  const progress = run && run.poses_total ? Math.round((100 * run.poses_done) / run.poses_total) : 0;
  const isChosen = canRun && status.stand_id === chosen;
  return h("article", { class: `card stand-card state-${status.state}${isChosen ? " chosen" : ""}`,
    dataset: { stand: status.stand_id } },
  h("header", { class: "row between" },
    h("div", {}, h("h3", {}, status.name), h("div", { class: "muted mono" }, status.stand_id)),
    stateBadge(status.state)),
  h("dl", { class: "facts" },
    h("dt", {}, t("stand.probe")), h("dd", { class: "mono probe-hint" }, status.probe_serial_hint || (run && run.probe_serial) || "–"),
    h("dt", {}, t("stand.angles")), h("dd", { class: "mono" }, angles(status.angles)),
    h("dt", {}, t("stand.due")), h("dd", { class: status.overdue ? "bad" : "" }, fmtDate(status.reference_due_date))),
  run ? h("div", { class: "progress", title: t("stand.progress", { done: run.poses_done, total: run.poses_total ?? "?" }) },
    h("div", { class: "bar", style: `width:${progress}%` })) : null,
  run ? h("p", { class: "muted" }, t("stand.runLine", { probe: run.probe_serial, operator: run.operator,
    done: run.poses_done, total: run.poses_total ?? "?" })) : null,
  status.overdue ? h("p", { class: "bad" }, t("stand.overdue")) : null,
  standCardHealth(status),  // last result, when, and out of control (stand.js)
  status.reachable === false ? h("p", { class: "bad" }, t("stand.unreachableHint", { stand: status.name })) : null,
  h("div", { class: "row end" },
    status.active_run_id
      ? h("a", { class: "button primary", href: `#/run/${status.active_run_id}` }, t("stand.watch"))
      : canRun ? h("button", { type: "button", class: isChosen ? "primary" : "ghost", "aria-pressed": String(isChosen),
        onclick: () => onSelect(status.stand_id) }, isChosen ? t("stand.chosen") : t("stand.select")) : null));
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

export function operatorView(main, standFromRoute = null) {
  const me = session().me;
  const canRun = me.permissions.includes("run");
  let statuses = [];
  let timer = null;
  let optionIds = "";
  let starting = false;
  let chosen = standFromRoute || localStorage.getItem(STAND_KEY) || "";

  const standSelect = h("select", { id: "stand", name: "stand", required: true });
  const standNote = h("p", { class: "bad note", id: "stand-note", role: "status", hidden: true });
  const serial = h("input", { id: "serial", name: "serial", required: true, autocomplete: "off", spellcheck: "false",
    inputmode: "text", class: "serial", placeholder: t("start.serialPlaceholder"), "aria-describedby": "serial-help" });
  const serialError = h("p", { class: "bad note", id: "serial-error", role: "alert", hidden: true });
  const scannedBadge = h("span", { class: "badge scanned", hidden: true }, t("start.scanned"));
  const hint = h("div", { class: "hint-row" });
  // The procedure (QA's: what is measured, how it is judged) from those the chosen stand runs; the operator is
  // whoever is signed in, as the certificate will name them: shown, not typed.
  const procedureSelect = h("select", { id: "procedure", name: "procedure" });
  const procedureNote = h("small", { class: "muted", id: "procedure-note" });
  const operator = h("output", { id: "operator", class: "operator-name" }, me.full_name || me.name);
  let procedures = [];
  let procedureIds = null;
  const startError = h("p", { class: "bad note", id: "start-error", role: "alert", hidden: true });
  const submit = h("button", { type: "submit", class: "primary big", id: "start" }, t("start.submit"));

  const form = canRun ? h("form", { class: "card start-form", id: "start-form", novalidate: true },
    h("h2", {}, t("start.title")),
    h("label", {}, h("span", {}, t("start.stand")), standSelect),
    standNote,
    h("label", {}, h("span", {}, t("start.serial"), " ", scannedBadge), serial,
      h("small", { class: "muted", id: "serial-help" }, t("start.serialHint"))),
    serialError,
    hint,
    h("label", {}, h("span", {}, t("start.procedure")), procedureSelect, procedureNote),
    h("div", { class: "field" }, h("span", {}, t("start.operator")), operator),
    startError,
    submit)
    : h("div", { class: "card start-form", id: "start-form-readonly" },
      h("h2", {}, t("start.title")),
      h("p", { id: "no-run-permission" }, t("start.notAllowed", { role: t(`role.${me.role}`) })));

  const cards = h("div", { class: "cards", id: "stand-cards" });
  main.replaceChildren(h("section", { class: "operator" }, form,
    h("section", {}, h("h2", {}, t("stands.title")), cards)));

  const chosenStatus = () => statuses.find((s) => s.stand_id === chosen);

  function choose(standId) {
    chosen = standId;
    if (standId) localStorage.setItem(STAND_KEY, standId);
    standSelect.value = standId;
    startError.hidden = true;
    render();
    serial.focus();
  }

  function renderOptions() {
    const ids = statuses.map((s) => s.stand_id).join("\n");
    if (ids !== optionIds) {
      optionIds = ids;
      standSelect.replaceChildren(h("option", { value: "" }, t("start.chooseStand")),
        ...statuses.map((s) => h("option", { value: s.stand_id })));
    }
    for (const option of standSelect.options) {
      const status = statuses.find((s) => s.stand_id === option.value);
      if (status) option.textContent = status.active_run_id ? `${status.name} · ${t(`state.${status.state}`)}` : status.name;
    }
    const known = statuses.some((s) => s.stand_id === chosen);
    if (standSelect.value !== (known ? chosen : "")) standSelect.value = known ? chosen : "";
  }

  /** The procedures the chosen stand runs (its stations entry's list; all of them when it has none). */
  function renderProcedures() {
    const status = chosenStatus();
    const allowed = status && status.procedures && status.procedures.length ? status.procedures : null;
    const offered = procedures.filter((p) => !p.problem && (!allowed || allowed.includes(p.name)));
    const ids = offered.map((p) => `${p.name}@${p.version}`).join("\n");
    if (ids !== procedureIds) {
      procedureIds = ids;
      const previous = procedureSelect.value || chosenProcedure;
      procedureSelect.replaceChildren(...offered.map((p) => h("option", { value: p.name },
        t("start.procedureOption", { name: p.name, version: p.version }))));
      const keep = offered.find((p) => p.name === previous) || offered.find((p) => p.name === DEFAULT_PROCEDURE)
        || offered[0];
      if (keep) procedureSelect.value = keep.name;
    }
    const current = offered.find((p) => p.name === procedureSelect.value);
    procedureNote.textContent = current ? procedureDescription(current) : t("start.noProcedure");
  }

  function renderHint() {
    const status = chosenStatus();
    hint.replaceChildren();
    if (status && status.probe_serial_hint && !status.active_run_id) {
      hint.append(h("span", { class: "muted" }, t("start.probeOnStand")),
        h("button", { type: "button", class: "chip mono", id: "use-hint",
          onclick: () => { serial.value = status.probe_serial_hint; validate(); serial.focus(); } },
        t("start.useSerial", { serial: status.probe_serial_hint })));
    }
  }

  function validate() {
    const problem = serialProblem(serial.value);
    serialError.hidden = !problem;
    serialError.textContent = problem || "";
    serial.setAttribute("aria-invalid", String(Boolean(problem)));
    const blocked = standProblem(chosenStatus());
    standNote.hidden = !blocked;
    standNote.textContent = blocked || "";
    submit.disabled = starting || !chosenStatus() || Boolean(blocked) || Boolean(problem) || !serial.value.trim()
      || !procedureSelect.value;
    return !submit.disabled;
  }

  function render() {
    if (canRun) {
      renderOptions();
      renderProcedures();
      renderHint();
      validate();
    }
    cards.replaceChildren(...statuses.map((s) => standCard(s, chosen, canRun, choose)));
  }

  async function poll() {
    try {
      statuses = await api("/stands/status");
      render();
    } catch (error) {
      if (error.status === 401) return navigate("#/signin");
    }
    timer = setTimeout(poll, POLL_MS);
  }

  async function start(event) {
    event?.preventDefault();
    if (!chosenStatus()) { standSelect.focus(); return; }
    if (!serial.value.trim()) { serial.focus(); return; }
    if (!validate()) { serial.select(); return; }
    starting = true;
    validate();
    startError.hidden = true;
    try {
      const run = await api("/runs", { method: "POST", body: {
        stand_id: chosen, probe_serial: serial.value.trim(),
        procedure: procedureSelect.value } });
      toast(t("msg.runStarted", { id: run.id }));
      navigate(`#/run/${run.id}`);
    } catch (error) {
      if (error.status === 401) { navigate("#/signin"); return; }
      startError.hidden = false;
      startError.textContent = error.message;
      startError.dataset.code = error.code || "";
      if (error.code === "stand_busy") { clearTimeout(timer); poll(); }
      serial.focus();
      serial.select();
    } finally {
      starting = false;
      validate();
    }
  }

  if (canRun) {
    form.addEventListener("submit", start);
    standSelect.addEventListener("change", () => choose(standSelect.value));
    scannerWatcher(serial, () => { scannedBadge.hidden = false; });
    serial.addEventListener("input", () => { scannedBadge.hidden = true; startError.hidden = true; validate(); });
    // Enter (a scanner's last key) while Start cannot start: say why instead of doing nothing.
    serial.addEventListener("keydown", (event) => {
      if (event.key !== "Enter" || !submit.disabled || starting) return;
      event.preventDefault();
      if (!chosenStatus()) {
        startError.hidden = false;
        startError.textContent = t("start.chooseStandFirst");
        startError.dataset.code = "";
      }
    });
  }

  // A scanner types into whatever has focus: send stray keystrokes to the serial field.
  function redirectKeys(event) {
    const target = event.target;
    if (!canRun || event.ctrlKey || event.metaKey || event.altKey || event.key.length !== 1) return;
    if (target.closest && target.closest("input, select, textarea, dialog")) return;
    serial.focus();
  }
  document.addEventListener("keydown", redirectKeys, true);

  if (canRun) {
    api("/procedures").then((found) => { procedures = found; render(); }).catch(() => {});
    procedureSelect.addEventListener("change", () => { chosenProcedure = procedureSelect.value; renderProcedures(); validate(); });
    render();
    serial.focus();
  }
  poll();

  return () => { clearTimeout(timer); document.removeEventListener("keydown", redirectKeys, true); };
}
