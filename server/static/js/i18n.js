// English and Simplified Chinese. The browser's language is the default; the switch is remembered.

const STRINGS = {
  en: {
    "app.title": "Probe calibration",
    "nav.operator": "Operator", "nav.qa": "Certificates", "nav.signOut": "Sign out",
    "signin.title": "Sign in", "signin.name": "User name", "signin.password": "Password",
    "signin.submit": "Sign in", "signin.hint": "The first admin's password was printed by rig serve.",
    "stands.title": "Stands", "stand.idle": "Idle", "stand.probe": "Probe on stand", "stand.due": "Stand calibration due",
    "stand.overdue": "Calibration overdue", "stand.unreachable": "Not reachable", "stand.watch": "Watch run",
    "stand.select": "Use this stand", "stand.angles": "Stand θ / φ",
    "start.title": "Start a calibration", "start.stand": "Stand", "start.serial": "Probe serial",
    "start.serialHint": "Scan the barcode on the probe, or type it and press Enter",
    "start.sequence": "Sequence", "start.operator": "Operator", "start.submit": "Start",
    "start.scanned": "Scanned", "start.useHint": "Use",
    "state.queued": "Queued", "state.running": "Running", "state.paused": "Paused", "state.suspended": "Suspended",
    "state.aborted": "Aborted", "state.failed": "Failed", "state.completed": "Completed", "state.idle": "Idle",
    "run.title": "Run", "run.poses": "Poses", "run.eta": "Time left", "run.pause": "Pause", "run.resume": "Resume",
    "run.abort": "Abort", "run.abortConfirm": "Abort this run? The stand stops and the run cannot be continued.",
    "run.back": "All stands", "run.current": "Current pose", "run.stage.moving": "Moving",
    "run.stage.in_position": "In position", "run.stage.settling": "Settling", "run.stage.committed": "Measured",
    "run.commanded": "Commanded θ / φ", "run.stand": "Stand θ / φ", "run.reading": "Reading ax / ay / az (g)",
    "run.legend.done": "done", "run.legend.current": "current", "run.legend.todo": "to come",
    "run.phase.calibration": "Calibration", "run.phase.verification": "Verification",
    "run.pass": "PASS", "run.fail": "FAIL", "run.certificate": "Certificate", "run.openCertificate": "Open certificate",
    "run.reason": "Reason", "run.maxError": "Max. error", "run.probe": "Probe", "run.operator": "Operator",
    "plot.inclination": "a) Inclination error", "plot.toolface": "b) Toolface error",
    "plot.xInclination": "stand inclination (°)", "plot.xToolface": "stand toolface (°)", "plot.error": "error (°)",
    "plot.limit": "limit", "plot.none": "No verification points on this certificate.",
    "qa.title": "Certificates", "qa.serial": "Probe serial", "qa.from": "Issued from", "qa.to": "to",
    "qa.stand": "Stand", "qa.result": "Result", "qa.status": "Status", "qa.any": "Any", "qa.search": "Search",
    "qa.number": "Number", "qa.issued": "Issued", "qa.none": "No certificates match.",
    "qa.pdf": "PDF", "qa.coefficients": "Coefficient file", "qa.json": "JSON", "qa.reissue": "Reissue",
    "qa.revoke": "Revoke", "qa.reissueTitle": "Reissue certificate", "qa.revokeTitle": "Revoke certificate",
    "qa.signature": "Signature", "qa.verified": "Valid, by this installation's key", "qa.notVerified": "NOT valid",
    "qa.history": "History of this probe", "qa.back": "Back to search", "qa.uncertainty": "Expanded uncertainty (k=2)",
    "qa.supersedes": "Supersedes", "qa.supersededBy": "Superseded by", "qa.revokedBecause": "Revoked",
    "qa.inclination": "Inclination", "qa.toolface": "Toolface", "qa.rms": "RMS", "qa.max": "max",
    "result.pass": "Pass", "result.fail": "Fail",
    "status.valid": "Valid", "status.superseded": "Superseded", "status.revoked": "Revoked",
    "dialog.reason": "Reason (goes into the record)", "dialog.cancel": "Cancel", "dialog.confirm": "Confirm",
    "msg.started": "Run started", "msg.reissued": "Reissued as", "msg.revoked": "Certificate revoked",
    "msg.connectionLost": "Connection lost; reconnecting…",
  },
  zh: {
    "app.title": "探管标定",
    "nav.operator": "操作员", "nav.qa": "证书", "nav.signOut": "退出登录",
    "signin.title": "登录", "signin.name": "用户名", "signin.password": "密码",
    "signin.submit": "登录", "signin.hint": "首个管理员的密码已由 rig serve 打印。",
    "stands.title": "标定台", "stand.idle": "空闲", "stand.probe": "台上探管", "stand.due": "标定台校准到期",
    "stand.overdue": "标定台校准已过期", "stand.unreachable": "无法连接", "stand.watch": "查看运行",
    "stand.select": "使用此标定台", "stand.angles": "标定台 θ / φ",
    "start.title": "开始标定", "start.stand": "标定台", "start.serial": "探管序列号",
    "start.serialHint": "扫描探管上的条码，或输入后按回车",
    "start.sequence": "标定序列", "start.operator": "操作员", "start.submit": "开始",
    "start.scanned": "已扫描", "start.useHint": "使用",
    "state.queued": "排队中", "state.running": "运行中", "state.paused": "已暂停", "state.suspended": "已挂起",
    "state.aborted": "已中止", "state.failed": "失败", "state.completed": "已完成", "state.idle": "空闲",
    "run.title": "运行", "run.poses": "位置", "run.eta": "剩余时间", "run.pause": "暂停", "run.resume": "继续",
    "run.abort": "中止", "run.abortConfirm": "中止此次运行？标定台将停止，运行无法继续。",
    "run.back": "全部标定台", "run.current": "当前位置", "run.stage.moving": "转动中",
    "run.stage.in_position": "已到位", "run.stage.settling": "等待稳定", "run.stage.committed": "已测量",
    "run.commanded": "指令 θ / φ", "run.stand": "标定台 θ / φ", "run.reading": "读数 ax / ay / az (g)",
    "run.legend.done": "已完成", "run.legend.current": "当前", "run.legend.todo": "待测",
    "run.phase.calibration": "标定", "run.phase.verification": "验证",
    "run.pass": "合格", "run.fail": "不合格", "run.certificate": "证书", "run.openCertificate": "打开证书",
    "run.reason": "原因", "run.maxError": "最大误差", "run.probe": "探管", "run.operator": "操作员",
    "plot.inclination": "a) 倾角误差", "plot.toolface": "b) 工具面向角误差",
    "plot.xInclination": "标定台倾角 (°)", "plot.xToolface": "标定台工具面向角 (°)", "plot.error": "误差 (°)",
    "plot.limit": "限值", "plot.none": "此证书没有验证点。",
    "qa.title": "证书", "qa.serial": "探管序列号", "qa.from": "签发日期从", "qa.to": "至",
    "qa.stand": "标定台", "qa.result": "结果", "qa.status": "状态", "qa.any": "全部", "qa.search": "搜索",
    "qa.number": "编号", "qa.issued": "签发时间", "qa.none": "没有符合条件的证书。",
    "qa.pdf": "PDF", "qa.coefficients": "系数文件", "qa.json": "JSON", "qa.reissue": "重新签发",
    "qa.revoke": "撤销", "qa.reissueTitle": "重新签发证书", "qa.revokeTitle": "撤销证书",
    "qa.signature": "签名", "qa.verified": "有效，由本系统密钥签名", "qa.notVerified": "无效",
    "qa.history": "此探管的历史", "qa.back": "返回搜索", "qa.uncertainty": "扩展不确定度 (k=2)",
    "qa.supersedes": "取代", "qa.supersededBy": "已被取代", "qa.revokedBecause": "已撤销",
    "qa.inclination": "倾角", "qa.toolface": "工具面向角", "qa.rms": "均方根", "qa.max": "最大",
    "result.pass": "合格", "result.fail": "不合格",
    "status.valid": "有效", "status.superseded": "已取代", "status.revoked": "已撤销",
    "dialog.reason": "原因（将记入记录）", "dialog.cancel": "取消", "dialog.confirm": "确认",
    "msg.started": "运行已开始", "msg.reissued": "已重新签发为", "msg.revoked": "证书已撤销",
    "msg.connectionLost": "连接中断，正在重新连接…",
  },
};

// ----- the operator's station (issue 13): merged into STRINGS below; keep this block together -----
const STATION = {
  en: {
    "nav.language": "Language",
    "signin.help": "Sign in with the name and password your administrator gave you.",
    "role.operator": "Operator", "role.qa": "QA", "role.admin": "Administrator",
    "msg.runStarted": "Run {id} started", "msg.network": "The server does not answer: check the network cable, then try again.",
    "msg.httpError": "The server refused the request ({status}).",
    "time.minutesSeconds": "{m} min {s} s", "time.seconds": "{s} s",
    "stand.chosen": "Chosen", "stand.progress": "{done} of {total} poses",
    "stand.runLine": "Probe {probe} · {operator} · {done} / {total}",
    "stand.unreachableHint": "Stand {stand} does not answer: check its cable and power.",
    "start.chooseStand": "Choose a stand…", "start.chooseStandFirst": "Choose the stand the probe is mounted on first.", "start.probeOnStand": "Probe on this stand:", "start.useSerial": "Use {serial}",
    "start.serialPlaceholder": "Scan or type the serial",
    "start.serialTooLong": "This serial has {length} characters; a serial has at most 64. Scan the label again.",
    "start.serialControl": "This serial has a character that cannot be printed. Scan the label again.",
    "start.standBusy": "Stand {stand} is busy with run {run} ({operator}). Wait for it to finish, or choose another stand.",
    "start.standOverdue": "Stand {stand} may not calibrate probes: its own calibration was due on {date}.",
    "start.notAllowed": "Your role ({role}) may watch the stands but not start runs. Sign in as an operator to start one.",
    "start.sequenceOption": "{name} ({poses} poses)",
    "phase.calibration": "Calibration", "phase.verification": "Verification",
    "quantity.inclination": "Inclination error", "quantity.toolface": "Toolface error", "quantity.azimuth": "Azimuth error",
    "quantity.inclination.symbol": "Δθ", "quantity.toolface.symbol": "Δφ", "quantity.azimuth.symbol": "Δψ",
    "decision.none": "Not decided yet", "decision.noDecision": "No decision",
    "run.titleId": "Run {id}", "run.stateLabel": "State", "run.decisionLabel": "Decision",
    "run.facts": "Stand {stand} · Probe {probe} · {sequence} · Operator {operator} · Started {started}",
    "run.timeLeft": "Time left: {time}", "run.phaseCount": "{phase} ({count} poses)",
    "run.currentOf": "{phase} {n} / {count}", "run.currentPosition": "Position #{position}", "run.position": "Position",
    "run.pausing": "Pausing…", "run.retryNow": "Retry now",
    "run.statusPaused": "Paused. The stand holds still; press Resume to go on.",
    "run.statusSuspended": "Suspended: {reason}",
    "run.statusSuspendedRetry": "Suspended: {reason} Retrying in {seconds} s.",
    "run.abortTitle": "Abort run {id}?", "run.abortButton": "Abort the run",
    "run.abortMessage": "The stand stops and this run cannot be continued. Say why: it goes into the record.",
    "run.legend.over": "over the limit", "run.tileError": "{symbol} {error}°",
    "run.openCertificateNumber": "Certificate {number}", "run.nextProbe": "Next probe",
    "run.maxErrors": "Largest error: inclination {inclination}°, toolface {toolface}°",
    "toast.pause": "Pausing after this pose", "toast.pausing": "Pausing after this pose…",
    "toast.resume": "Resuming", "toast.retry": "Asking the stand and the probe again now",
    "toast.abort": "Aborting: the stand stops",
    "verdict.exceeded": "{quantity} up to {worst}° exceeded the limit of ±{limit}° at {count} verification poses: {poses}.",
    "verdict.within": "Every verification pose is within its limits.",
    "verdict.fitFailed": "The calibration poses do not fit the probe's error model well enough.",
    "verdict.nextLabel": "Next:",
    "verdict.nextPass": "Take the probe off the stand and attach its certificate.",
    "verdict.nextFail": "Remount the probe and run it again. If it fails a second time, set it aside and call QA.",
    "verdict.nextFailed": "Fix what the reason above says, then start the probe again.",
    "verdict.nextAborted": "Remount the probe if needed and start it again when ready.",
  },
  zh: {
    "nav.language": "语言",
    "signin.help": "请使用管理员提供的用户名和密码登录。",
    "role.operator": "操作员", "role.qa": "质检", "role.admin": "管理员",
    "msg.runStarted": "运行 {id} 已开始", "msg.network": "服务器无应答：请检查网线后重试。",
    "msg.httpError": "服务器拒绝了请求（{status}）。",
    "time.minutesSeconds": "{m} 分 {s} 秒", "time.seconds": "{s} 秒",
    "stand.chosen": "已选择", "stand.progress": "已完成 {done} / {total} 个位置",
    "stand.runLine": "探管 {probe} · {operator} · {done} / {total}",
    "stand.unreachableHint": "标定台 {stand} 无应答：请检查其电缆和电源。",
    "start.chooseStand": "请选择标定台…", "start.chooseStandFirst": "请先选择安装该探管的标定台。", "start.probeOnStand": "此标定台上的探管：", "start.useSerial": "使用 {serial}",
    "start.serialPlaceholder": "扫描或输入序列号",
    "start.serialTooLong": "此序列号有 {length} 个字符；序列号最多 64 个字符。请重新扫描标签。",
    "start.serialControl": "此序列号包含无法打印的字符。请重新扫描标签。",
    "start.standBusy": "标定台 {stand} 正在执行运行 {run}（{operator}）。请等待其结束，或选择其他标定台。",
    "start.standOverdue": "标定台 {stand} 不能标定探管：其自身校准已于 {date} 到期。",
    "start.notAllowed": "您的角色（{role}）可以查看标定台，但不能开始运行。请以操作员身份登录后开始。",
    "start.sequenceOption": "{name}（{poses} 个位置）",
    "phase.calibration": "标定", "phase.verification": "验证",
    "quantity.inclination": "倾角误差", "quantity.toolface": "工具面向角误差", "quantity.azimuth": "方位角误差",
    "quantity.inclination.symbol": "Δθ", "quantity.toolface.symbol": "Δφ", "quantity.azimuth.symbol": "Δψ",
    "decision.none": "尚未判定", "decision.noDecision": "无判定",
    "run.titleId": "运行 {id}", "run.stateLabel": "状态", "run.decisionLabel": "判定",
    "run.facts": "标定台 {stand} · 探管 {probe} · {sequence} · 操作员 {operator} · 开始于 {started}",
    "run.timeLeft": "剩余时间：{time}", "run.phaseCount": "{phase}（{count} 个位置）",
    "run.currentOf": "{phase} {n} / {count}", "run.currentPosition": "位置 #{position}", "run.position": "位置",
    "run.pausing": "正在暂停…", "run.retryNow": "立即重试",
    "run.statusPaused": "已暂停。标定台保持静止；按“继续”以继续。",
    "run.statusSuspended": "已挂起：{reason}",
    "run.statusSuspendedRetry": "已挂起：{reason} {seconds} 秒后重试。",
    "run.abortTitle": "中止运行 {id}？", "run.abortButton": "中止运行",
    "run.abortMessage": "标定台将停止，此次运行无法继续。请说明原因：将记入记录。",
    "run.legend.over": "超出限值", "run.tileError": "{symbol} {error}°",
    "run.openCertificateNumber": "证书 {number}", "run.nextProbe": "下一支探管",
    "run.maxErrors": "最大误差：倾角 {inclination}°，工具面向角 {toolface}°",
    "toast.pause": "将在此位置测完后暂停", "toast.pausing": "将在此位置测完后暂停…",
    "toast.resume": "正在继续", "toast.retry": "正在重新连接标定台和探管",
    "toast.abort": "正在中止：标定台将停止",
    "verdict.exceeded": "{quantity}最大 {worst}°，在 {count} 个验证位置超出 ±{limit}° 的限值：{poses}。",
    "verdict.within": "所有验证位置均在限值以内。",
    "verdict.fitFailed": "标定位置的数据与探管误差模型拟合不佳。",
    "verdict.nextLabel": "下一步：",
    "verdict.nextPass": "将探管从标定台取下，并附上其证书。",
    "verdict.nextFail": "重新安装探管并再次运行。如第二次仍不合格，请将其放在一边并联系质检。",
    "verdict.nextFailed": "按上面的原因排除问题，然后重新开始该探管。",
    "verdict.nextAborted": "如有需要请重新安装探管，准备好后重新开始。",
  },
};
for (const code of Object.keys(STATION)) Object.assign(STRINGS[code], STATION[code]);
// ----- end of the operator's station block -----

const STORAGE_KEY = "rig.lang";
let current = localStorage.getItem(STORAGE_KEY)
  || ((navigator.language || "en").toLowerCase().startsWith("zh") ? "zh" : "en");
const listeners = new Set();

export function lang() { return current; }

/** The text of `key` in the chosen language, with {name} filled from `params`. */
export function t(key, params = null) {
  const text = (STRINGS[current] && STRINGS[current][key]) || STRINGS.en[key] || key;
  return params ? text.replace(/\{(\w+)\}/g, (whole, name) => (name in params ? String(params[name]) : whole)) : text;
}

/** Every key and text, by language (for the tests: every key has both texts). */
export function catalogue() { return STRINGS; }

export function setLang(code) {
  if (!STRINGS[code]) return;
  current = code;
  localStorage.setItem(STORAGE_KEY, code);
  applyStatic();
  for (const listener of listeners) listener(code);
}

export function onLangChange(listener) { listeners.add(listener); }

/** Translate every element with data-i18n (the static parts of index.html). */
export function applyStatic(root = document) {
  document.documentElement.lang = current === "zh" ? "zh-CN" : "en";
  for (const el of root.querySelectorAll("[data-i18n]")) el.textContent = t(el.dataset.i18n);
  for (const el of root.querySelectorAll("[data-i18n-label]")) el.setAttribute("aria-label", t(el.dataset.i18nLabel));
  for (const button of document.querySelectorAll("[data-lang]")) {
    button.classList.toggle("active", button.dataset.lang === current);
    button.setAttribute("aria-pressed", String(button.dataset.lang === current));
  }
}
