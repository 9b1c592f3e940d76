"""The API's messages for people, in English and Simplified Chinese, keyed by a stable error code.

Why one catalogue: an error body is `{"code", "params", "detail"}`; the code and its params are the
contract a program reads, the detail is the same fact said to a person in the caller's language
(Accept-Language). The texts say what is wrong and what to do, in the operator's terms: no CLI
commands, function or class names, or device URLs (the CLI keeps its own hints in the domain
errors' messages). A device problem says what to check.

Texts are str.format templates over the code's params; a missing param is shown as "?", never an
exception, so a message can never turn an error answer into a server error.
"""

from __future__ import annotations

import re
import string

LANGUAGES = ("en", "zh")
DEFAULT_LANGUAGE = "en"

#: code -> {"en": template, "zh": template}. Keep the codes stable: clients match on them.
MESSAGES: dict[str, dict[str, str]] = {
    # ----- generic, by HTTP status (an HTTPException raised with a plain string) -----------------------
    "bad_request": {"en": "The request cannot be carried out as given.",
                    "zh": "无法按所给内容执行此请求。"},
    "not_signed_in": {"en": "You are not signed in: sign in again.",
                      "zh": "您尚未登录：请重新登录。"},
    "forbidden": {"en": "Your role may not do this; ask an administrator.",
                  "zh": "您的角色无权执行此操作；请联系管理员。"},
    "not_found": {"en": "The item does not exist (any more).",
                  "zh": "该项目不存在（或已不存在）。"},
    "conflict": {"en": "This cannot be done in the item's present state.",
                 "zh": "该项目当前的状态不允许此操作。"},
    "request_too_large": {"en": "The request is too large.",
                          "zh": "请求内容过大。"},
    "invalid_request": {"en": "Some fields of the request are not valid: {fields}.",
                        "zh": "请求中有字段无效：{fields}。"},
    "too_many_requests": {"en": "Too many attempts; wait a moment and try again.",
                          "zh": "尝试次数过多；请稍候再试。"},
    "server_error": {"en": "The server failed to do this; try again, and if it happens again call the "
                           "system administrator.",
                     "zh": "服务器未能完成此操作；请重试，如再次发生请联系系统管理员。"},
    "unavailable": {"en": "The service is not available right now; try again in a few seconds.",
                    "zh": "服务暂时不可用；请几秒后再试。"},

    # ----- signing in ---------------------------------------------------------------------------------
    "sign_in_failed": {"en": "The name or password is wrong, or the user is disabled.",
                       "zh": "用户名或密码错误，或该用户已被停用。"},
    "sign_in_rate_limited": {"en": "Too many failed sign-ins; try again in {wait_s} s.",
                             "zh": "登录失败次数过多；请在 {wait_s} 秒后再试。"},
    "token_invalid": {"en": "The token is unknown, expired or revoked (a browser session is not a bearer token), or "
                            "its user is disabled: ask an administrator for a token.",
                      "zh": "令牌未知、已过期或已撤销（浏览器会话不能用作令牌），或其用户已被停用：请向管理员申请令牌。"},
    "session_ended": {"en": "Your session has ended: sign in again.",
                      "zh": "您的会话已结束：请重新登录。"},
    "cross_site_refused": {"en": "A page of another site ({origin}) may not act for you: open the calibration "
                                 "page itself.",
                           "zh": "其他网站的页面（{origin}）无权代您操作：请直接打开标定系统页面。"},
    "role_forbidden": {"en": "User {user} has the role {role}, which may not do this; it needs the role {roles}.",
                       "zh": "用户 {user} 的角色是 {role}，无权执行此操作；需要以下角色之一：{roles}。"},

    # ----- procedures, who decides, release by QA ---------------------------------------------------------
    "option_set_by_procedure": {
        "en": "{options}: set by the procedure; ask QA for a procedure version.",
        "zh": "{options}：由标定规程规定；如需更改，请联系质量部门发布新的规程版本。"},
    "operator_not_signed_in_user": {
        "en": "A run is started in the name of the signed-in user ({user}): sign in as the person who runs the "
              "calibration.",
        "zh": "标定以当前登录用户（{user}）的名义进行：请以实际操作人员的身份登录。"},
    "unknown_procedure": {"en": "Unknown procedure {name}: choose one of the procedures offered.",
                          "zh": "未知的标定规程 {name}：请从提供的规程中选择。"},
    "unknown_sequence": {"en": "Unknown sequence {name}, or no procedure calibrates with it: choose a procedure.",
                         "zh": "未知的序列 {name}，或没有规程使用该序列：请选择一个标定规程。"},
    "procedure_sequence_mismatch": {
        "en": "Procedure {procedure} calibrates with {calibration}, not {sequence}: choose the procedure alone.",
        "zh": "规程 {procedure} 使用序列 {calibration}，而不是 {sequence}：请只选择规程。"},
    "procedure_ambiguous": {"en": "Several procedures calibrate with {sequence} ({procedures}): choose one of them.",
                            "zh": "有多个规程使用序列 {sequence}（{procedures}）：请选择其中一个。"},
    "procedure_invalid": {"en": "The procedure cannot be used: {reason}",
                          "zh": "该标定规程无法使用：{reason}"},
    "procedure_version_conflict": {"en": "{reason}", "zh": "规程版本号冲突：{reason}"},
    "stand_unreferenced": {
        "en": "Stand {stand} has no reference calibration on record, and procedure {procedure} needs one: an "
              "administrator records the stand's reference certificate.",
        "zh": "标定台 {stand} 没有登记的参考校准证书，而规程 {procedure} 要求有：请管理员登记该标定台的参考证书。"},
    "stand_out_of_control": {
        "en": "Stand {stand} is out of control on its health chart and procedure {procedure} refuses new runs until "
              "QA has reviewed it: call QA. ({reason})",
        "zh": "标定台 {stand} 的状态控制图失控，规程 {procedure} 在质量人员复核前拒绝新的运行：请联系质量部门。（{reason}）"},
    "procedure_not_allowed_on_stand": {
        "en": "Procedure {procedure} is not run on stand {stand}; this stand runs {procedures}.",
        "zh": "标定台 {stand} 不执行规程 {procedure}；此标定台执行：{procedures}。"},
    "release_own_run": {"en": "You started this run: another QA user releases or rejects it.",
                        "zh": "此标定由您发起：须由另一位质量人员放行或驳回。"},

    # ----- stands ---------------------------------------------------------------------------------------
    "stand_busy": {"en": "Stand {stand} is busy with run {run_id}: wait for it to finish, or choose another stand.",
                   "zh": "标定台 {stand} 正在执行运行 {run_id}：请等待其结束，或选择其他标定台。"},
    "stand_calibration_overdue": {
        "en": "Stand {stand} may not calibrate probes: its own calibration was due on {due_date}. "
              "Have the stand recalibrated.",
        "zh": "标定台 {stand} 不能标定探管：其自身校准已于 {due_date} 到期。请先校准标定台。"},
    "stand_not_connected": {"en": "Stand {stand} is not connected to this station; its stands: {stands}.",
                            "zh": "标定台 {stand} 未连接到本工作站；本工作站的标定台：{stands}。"},
    "stand_not_found": {"en": "There is no stand {stand}.", "zh": "不存在标定台 {stand}。"},
    "stand_not_answering": {"en": "Stand {stand} does not answer: check its cable and power.",
                            "zh": "标定台 {stand} 无应答：请检查其电缆和电源。"},

    # ----- probes ---------------------------------------------------------------------------------------
    "probe_serial_invalid": {
        "en": "The probe serial {problem}: scan the label again, or type it (at most 64 characters).",
        "zh": "探管序列号{problem}：请重新扫描标签，或手动输入（最多 64 个字符）。"},
    "probe_serial_mismatch": {
        "en": "The probe on stand {stand} has serial {found}, not {serial}: mount the probe {serial}, "
              "or scan the label of the probe that is mounted.",
        "zh": "标定台 {stand} 上的探管序列号是 {found}，而不是 {serial}：请安装探管 {serial}，或扫描已安装探管的标签。"},
    "probe_not_found": {"en": "No probe with serial {serial} is known here.",
                        "zh": "此处没有序列号为 {serial} 的探管记录。"},
    "user_not_found": {"en": "There is no user {user}.", "zh": "不存在用户 {user}。"},
    "probe_not_answering": {"en": "The probe on stand {stand} does not answer: check that it is mounted, its cable "
                                  "is plugged in and it has power.",
                            "zh": "标定台 {stand} 上的探管无应答：请检查探管是否已安装、电缆是否插好以及是否通电。"},

    # ----- runs -----------------------------------------------------------------------------------------
    "run_not_found": {"en": "There is no run {run_id}.", "zh": "不存在运行 {run_id}。"},
    "run_state_conflict": {"en": "Run {run_id} is {state}: this cannot be done now.",
                           "zh": "运行 {run_id} 的状态为“{state}”：现在无法执行此操作。"},
    "run_finished": {"en": "The run has already ended.", "zh": "该运行已经结束。"},
    "run_locked": {"en": "Another station is running this run right now; control it there.",
                   "zh": "另一工作站正在执行此运行；请在那里操作。"},
    "run_engine_unavailable": {"en": "The run controller is restarting; try again in a few seconds. Runs that "
                                     "were under way go on where they stopped.",
                               "zh": "运行控制程序正在重启；请几秒后再试。进行中的运行将从中断处继续。"},
    "sequence_invalid": {"en": "The sequence cannot be used: {reason}",
                         "zh": "无法使用该标定序列：{reason}"},
    "sequence_not_found": {"en": "There is no sequence {name}.", "zh": "不存在标定序列 {name}。"},

    # ----- certificates and the database ------------------------------------------------------------------
    "certificate_not_found": {"en": "There is no certificate {certificate_id}.",
                              "zh": "不存在证书 {certificate_id}。"},
    "certificate_conflict": {"en": "The certificate cannot be stored as given: {reason}",
                             "zh": "无法按所给内容保存该证书：{reason}"},
    "certificate_invalid": {"en": "The certificate's content is not valid: {reason}",
                            "zh": "证书内容无效：{reason}"},
    "firmware_file_invalid": {"en": "The coefficient file cannot be made: {reason}",
                              "zh": "无法生成系数文件：{reason}"},
    "date_invalid": {"en": "{name} is not a date: write it as YYYY-MM-DD.",
                     "zh": "{name} 不是日期：请按 YYYY-MM-DD 格式填写。"},
    # ----- why a run is where it is (a run's `reason`, said for people: describe_reason) -------------------
    "run_aborted_by": {"en": "Aborted by {by}.", "zh": "由 {by} 中止。"},
    "run_aborted_by_reason": {"en": "Aborted by {by}: {why}", "zh": "由 {by} 中止：{why}"},
    "run_paused_by_operator": {"en": "Paused by an operator.", "zh": "已由操作员暂停。"},
    "probe_not_settled": {"en": "The probe on stand {stand} did not hold still at position {position}: check that "
                                "it is clamped and that nothing shakes the stand, then start again.",
                          "zh": "标定台 {stand} 上的探管在位置 {position} 未能稳定：请检查探管是否夹紧、标定台是否受到振动，然后重新开始。"},
    "stand_estop": {"en": "Stand {stand} reports an emergency stop: make the stand safe, release the emergency stop, "
                          "then start again.",
                    "zh": "标定台 {stand} 报告急停：请确认标定台安全，释放急停按钮，然后重新开始。"},
    "stand_alarm": {"en": "Stand {stand} reports an alarm ({alarm}): check the stand, clear the alarm, then start again.",
                    "zh": "标定台 {stand} 报告报警（{alarm}）：请检查标定台并清除报警，然后重新开始。"},
    "stand_not_in_position": {"en": "Stand {stand} did not reach its position in time: check that nothing blocks "
                                    "it, then start again.",
                              "zh": "标定台 {stand} 未能按时到达位置：请检查是否有物体阻挡，然后重新开始。"},
    "database_write_refused": {"en": "The results could not be written (the disk is full or not writable): call the "
                                     "system administrator. The run goes on when the disk takes them again.",
                               "zh": "结果无法写入（磁盘已满或不可写）：请联系系统管理员。磁盘恢复后运行将继续。"},
    "fit_failed": {"en": "The measured poses cannot determine the probe's error model: check that the probe is "
                         "clamped, then start again.",
                   "zh": "测量数据无法确定探管误差模型：请检查探管是否夹紧，然后重新开始。"},
    "run_stopped": {"en": "The run stopped: {reason}", "zh": "运行已停止：{reason}"},
    "database_too_new": {"en": "The database was made by a newer version of this software; call the system "
                               "administrator.",
                         "zh": "数据库由更新版本的软件创建；请联系系统管理员。"},
}

#: Which generic code an HTTP status gets when nothing more specific is known.
CODE_OF_STATUS = {400: "bad_request", 401: "not_signed_in", 403: "forbidden", 404: "not_found", 409: "conflict",
                  413: "request_too_large", 422: "invalid_request", 429: "too_many_requests", 500: "server_error",
                  503: "unavailable"}

#: Words used inside messages (run states, serial problems), by language.
WORDS: dict[str, dict[str, str]] = {
    "state.queued": {"en": "queued", "zh": "排队中"},
    "state.running": {"en": "running", "zh": "运行中"},
    "state.paused": {"en": "paused", "zh": "已暂停"},
    "state.suspended": {"en": "suspended", "zh": "已挂起"},
    "state.aborted": {"en": "aborted", "zh": "已中止"},
    "state.failed": {"en": "failed", "zh": "失败"},
    "state.completed": {"en": "completed", "zh": "已完成"},
    "state.awaiting_release": {"en": "awaiting QA's release", "zh": "待质量放行"},
    "state.rejected": {"en": "rejected by QA", "zh": "已被质量驳回"},
    "role.operator": {"en": "operator", "zh": "操作员"},
    "role.qa": {"en": "qa", "zh": "质检"},
    "role.admin": {"en": "admin", "zh": "管理员"},
    "serial.empty": {"en": "is empty", "zh": "为空"},
    "serial.too_long": {"en": "has {length} characters, more than 64", "zh": "有 {length} 个字符，超过 64 个"},
    "serial.control": {"en": "contains a character that is not printable", "zh": "包含不可打印的字符"},
}


class _Missing(dict):
    def __missing__(self, key: str) -> str:
        return "?"


def language(accept_language: str | None) -> str:
    """The caller's language from an Accept-Language header: "zh" or "en" (the highest q that we have)."""
    best, best_q = DEFAULT_LANGUAGE, -1.0
    for position, part in enumerate((accept_language or "").split(",")[:20]):
        tag, _, rest = part.strip().partition(";")
        q = 1.0
        if rest.strip().startswith("q="):
            try:
                q = float(rest.strip()[2:])
            except ValueError:
                q = 0.0
        primary = tag.strip().lower().split("-")[0]
        if primary in LANGUAGES and q > best_q:
            best, best_q = primary, q - position * 1e-6  # equal q: the first one listed wins
    return best


def word(key: str, lang: str, **params) -> str:
    texts = WORDS.get(key)
    if texts is None:
        return key.split(".")[-1]
    return string.Formatter().vformat(texts.get(lang) or texts[DEFAULT_LANGUAGE], (), _Missing(params))


def message(code: str, params: dict | None, lang: str) -> str:
    """The text of `code` in `lang` (en when the code has none), with the params filled in."""
    texts = MESSAGES.get(code) or MESSAGES["server_error"]
    template = texts.get(lang) or texts[DEFAULT_LANGUAGE]
    params = params or {}
    values = _Missing({key: _shown(key, value, lang, params) for key, value in params.items()})
    return string.Formatter().vformat(template, (), values)


def _shown(key: str, value, lang: str, params: dict) -> str:
    if key == "state" and isinstance(value, str):
        return word(f"state.{value}", lang)
    if key == "role" and isinstance(value, str):
        return word(f"role.{value}", lang)
    if key == "roles" and isinstance(value, (list, tuple)):
        return ", ".join(word(f"role.{role}", lang) for role in value)
    if key == "problem" and isinstance(value, str):
        return word(f"serial.{value}", lang, **params)
    if isinstance(value, (list, tuple)):
        return ", ".join(str(v) for v in value)
    return "?" if value is None else str(value)


#: A run's journal reason (runner text, written for the log) -> (pattern, code). First match wins.
_REASONS = [
    (r"^aborted by (?P<by>[^:]+): (?P<why>.+)$", "run_aborted_by_reason"),
    (r"^aborted by (?P<by>.+)$", "run_aborted_by"),
    (r"^paused by an operator", "run_paused_by_operator"),
    (r"reports serial (?P<found>\S+), not (?P<serial>[^:\s]+)", "probe_serial_mismatch"),
    (r"never settled at position (?P<position>\d+)", "probe_not_settled"),
    (r"database refused a write", "database_write_refused"),
    (r"alarm estop", "stand_estop"),
    (r"alarm (?P<alarm>\w+)", "stand_alarm"),
    (r"not in position|did not reach", "stand_not_in_position"),
    (r"^probe on ", "probe_not_answering"),
    (r"cannot determine|rank[- ]deficient|singular|underdetermined", "fit_failed"),
]
_SUSPENDED_DEFAULT = "stand_not_answering"  # a suspension is a device that stopped answering (or the database)
_DEVELOPER_BITS = [r"\b[a-z][a-z0-9+-]*://\S+", r"\b[A-Z]\w*(Error|Exception)\b:?", r"`[^`]*`", r"\(\s*\)"]


def describe_reason(reason: str | None, state: str | None, stand_id: str, lang: str) -> str | None:
    """A run's reason (the runner's text, which may carry device URLs and exception names) said for an
    operator in `lang`: what happened and what to check. None when there is nothing to say."""
    if not reason or reason.startswith(("resumed by", "the devices and the database answer again")):
        return None
    for pattern, code in _REASONS:
        found = re.search(pattern, reason)
        if found:
            params = {"stand": stand_id, **{k: v for k, v in found.groupdict().items() if v is not None}}
            return message(code, params, lang)
    if state == "suspended":
        return message(_SUSPENDED_DEFAULT, {"stand": stand_id}, lang)
    text = reason
    for bit in _DEVELOPER_BITS:
        text = re.sub(bit, "", text)
    return message("run_stopped", {"reason": " ".join(text.split()).strip(" ;:,")}, lang)
