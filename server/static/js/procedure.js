// A procedure said for people, in the chosen language: QA's own description where the procedure gives one
// in that language (description, description_zh), else a sentence made from what the procedure measures and
// how it decides. The shipped procedures' descriptions are English; a Chinese screen says what they measure
// in Chinese rather than show a text its operator may not read.

import { t, lang } from "./i18n.js";

function degrees(value) {
  return value === null || value === undefined ? "–" : String(Number(value));
}

export function procedureDescription(procedure) {
  if (!procedure) return "";
  const own = lang() === "en" ? procedure.description : procedure[`description_${lang()}`];
  if (own) return own;
  if (!procedure.calibration) return "";
  const decision = procedure.decision || {};
  const verification = (procedure.verification || []).join(t("procedure.listSeparator")) || "–";
  return t("procedure.madeUp", {
    calibration: procedure.calibration,
    model: procedure.model || "–",
    verification,
    inclination: degrees(decision.max_inclination_error_deg),
    toolface: degrees(decision.max_toolface_error_deg),
    sampling: procedure.run_options?.adaptive_sampling ? t("procedure.adaptive") : "",
    release: t(procedure.release === "qa" ? "procedure.releaseQa" : "procedure.releaseAutomatic"),
  });
}
