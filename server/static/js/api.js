// The API client: same-origin fetch (the session cookie goes along), JSON in and out, the chosen language
// in Accept-Language (the server words its messages in it), and errors as ApiError carrying the server's
// {"code", "params", "detail"}: the detail is already in the caller's language.

import { lang, t } from "./i18n.js";

export class ApiError extends Error {
  constructor(status, body) {
    super((body && typeof body.detail === "string" && body.detail) || t("msg.httpError", { status }));
    this.status = status;
    this.code = (body && body.code) || null;
    this.params = (body && body.params) || {};
  }
}

export function acceptLanguage() {
  return lang() === "zh" ? "zh-CN,zh;q=0.9" : "en";
}

export async function api(path, { method = "GET", body } = {}) {
  const options = { method, credentials: "same-origin",
    headers: { Accept: "application/json", "Accept-Language": acceptLanguage() } };
  if (body !== undefined) {
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(`/api${path}`, options);
  } catch {
    throw new ApiError(0, { code: "network", detail: t("msg.network") });
  }
  if (response.status === 204) return null;
  const data = await response.json().catch(() => ({}));
  if (!response.ok) throw new ApiError(response.status, data);
  return data;
}

export function query(params) {
  const parts = Object.entries(params).filter(([, v]) => v !== "" && v !== null && v !== undefined)
    .map(([k, v]) => `${encodeURIComponent(k)}=${encodeURIComponent(v)}`);
  return parts.length ? `?${parts.join("&")}` : "";
}
