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

// ----- QA workspace (runs.js, stand.js, audit.js, admin.js, qa.js search): one block, merged below -----
const QA_STRINGS = {
  en: {
    "nav.runs": "Runs", "nav.audit": "Audit", "nav.admin": "Admin",
    "runs.title": "Runs", "runs.run": "Run", "runs.none": "No runs match.", "runs.started": "Started",
    "runs.ended": "Ended", "runs.from": "From",
    "stand.lastRun": "Last run", "stand.noRuns": "No runs yet", "stand.references": "Reference calibrations (history)",
    "stand.recorded": "Recorded", "stand.inForce": "in force",
    "health.title": "Stand health", "health.ok": "In control", "health.ooc": "Out of control",
    "health.baseline": "Baseline", "health.poseError": "Stand pose error (°, 1σ)",
    "health.rmsInclination": "Verification RMS, inclination (°)", "health.rmsToolface": "Verification RMS, toolface (°)",
    "health.probeNoise": "Probe noise (g, 1σ; charted, not judged)", "health.noPoints": "No completed runs yet.",
    "health.rule": "Limits from the stand's first 5 completed runs: centre line and 3σ (individuals chart); a point is out of control above 3σ, with 2 of 3 above 2σ, or 8 in a row above the centre.",
    "health.oocSince": "Out of control: runs", "health.ackHint": "QA reviews the stand and acknowledges it; a procedure may refuse new runs until then.",
    "health.acknowledge": "Acknowledge", "health.rebaseline": "Restart baseline", "health.acks": "Acknowledgements",
    "health.ackTitle": "Acknowledge the out-of-control points", "health.rebaselineTitle": "Restart the baseline (stand repaired or re-referenced)",
    "health.acked": "Acknowledged",
    "audit.title": "Audit log", "audit.at": "When", "audit.user": "User", "audit.action": "Action", "audit.target": "Target",
    "audit.detail": "Detail", "audit.none": "No entries match.",
    "admin.title": "Administration", "admin.only": "Only an administrator may open this page.",
    "admin.users": "Users", "admin.userName": "User name", "admin.fullName": "Full name (printed on certificates)",
    "admin.role": "Role", "admin.password": "Password", "admin.passwordHint": "At least 10 characters; empty: one is generated",
    "admin.addUser": "Add user", "admin.created": "Created", "admin.actions": "Actions", "admin.enabled": "Enabled",
    "admin.disabled": "Disabled", "admin.enable": "Enable", "admin.disable": "Disable", "admin.resetPassword": "Reset password",
    "admin.tokens": "Tokens", "admin.disabledMsg": "User disabled", "admin.enabledMsg": "User enabled",
    "admin.newPasswordFor": "New password for", "admin.passwordOf": "Password of", "admin.shownOnce": "Shown once: copy it now.",
    "admin.tokenLabel": "Label", "admin.expiresDays": "Expires in (days)", "admin.createToken": "Create token",
    "admin.pickUser": "Choose “Tokens” on a user to see and make their tokens.", "admin.tokenId": "Id",
    "admin.expires": "Expires", "admin.revoked": "Revoked", "admin.live": "Live", "admin.noTokens": "No tokens.",
    "admin.tokenRevoked": "Token revoked", "admin.tokenFor": "Token for {user}",
    "admin.stands": "Stands: reference calibration", "admin.standsHint": "Each change is kept as history; certificates name the reference they used.",
    "admin.refCertificate": "Reference certificate", "admin.refDue": "Due date", "admin.refUncertainty": "Uncertainty (±°)",
    "admin.traceability": "Traceability", "admin.save": "Save", "admin.saved": "Saved", "admin.history": "History and health",
    "admin.procedures": "Procedures", "admin.procedure": "Procedure", "admin.version": "Version", "admin.description": "Description",
    "admin.sha256": "SHA-256", "admin.newVersion": "New version (procedure file, TOML)", "admin.addVersion": "Add version",
    "admin.versionAdded": "Procedure version added", "admin.noProcedures": "No procedures are available on this server.",
    "role.operator": "Operator", "role.qa": "QA", "role.admin": "Admin",
    "qa.q": "Number or serial", "qa.stands": "Stands", "qa.run": "Run", "qa.anyStand": "All stands",
    "fleet.title": "Fleet by probe model", "fleet.model": "Probe model", "fleet.unknown": "model not stated",
    "fleet.certificates": "valid certificates", "fleet.bias": "Bias b (g)", "fleet.scale": "Scale k_ii",
    "fleet.misalignment": "Misalignment k_ij", "fleet.outliers": "Outliers", "fleet.coefficient": "Coefficient",
    "fleet.value": "Value", "fleet.z": "Modified z", "fleet.noOutliers": "No outliers.",
    "fleet.none": "No valid certificates yet.", "fleet.link": "Fleet by probe model",
    "fleet.rule": "centre: median; an outlier's modified z-score 0.6745·(x − median)/MAD is beyond ±3.5",
  },
  zh: {
    "nav.runs": "运行记录", "nav.audit": "审计", "nav.admin": "管理",
    "runs.title": "运行记录", "runs.run": "运行", "runs.none": "没有符合条件的运行。", "runs.started": "开始时间",
    "runs.ended": "结束时间", "runs.from": "从",
    "stand.lastRun": "最近一次运行", "stand.noRuns": "尚无运行", "stand.references": "参考校准（历史）",
    "stand.recorded": "记录时间", "stand.inForce": "现行",
    "health.title": "标定台状态", "health.ok": "受控", "health.ooc": "失控",
    "health.baseline": "基线", "health.poseError": "标定台姿态误差（°，1σ）",
    "health.rmsInclination": "验证均方根误差，倾角（°）", "health.rmsToolface": "验证均方根误差，工具面向角（°）",
    "health.probeNoise": "探管噪声（g，1σ；仅绘制，不判定）", "health.noPoints": "尚无已完成的运行。",
    "health.rule": "控制限来自标定台最初 5 次完成的运行：中心线与 3σ（单值控制图）；超出 3σ、3 点中 2 点超出 2σ、或连续 8 点高于中心线即为失控。",
    "health.oocSince": "失控：运行", "health.ackHint": "由质量人员检查标定台并确认；在此之前，规程可拒绝新的运行。",
    "health.acknowledge": "确认", "health.rebaseline": "重建基线", "health.acks": "确认记录",
    "health.ackTitle": "确认失控点", "health.rebaselineTitle": "重建基线（标定台已修理或重新溯源）",
    "health.acked": "已确认",
    "audit.title": "审计日志", "audit.at": "时间", "audit.user": "用户", "audit.action": "操作", "audit.target": "对象",
    "audit.detail": "详情", "audit.none": "没有符合条件的记录。",
    "admin.title": "系统管理", "admin.only": "只有管理员可以打开此页面。",
    "admin.users": "用户", "admin.userName": "用户名", "admin.fullName": "姓名（打印在证书上）",
    "admin.role": "角色", "admin.password": "密码", "admin.passwordHint": "至少 10 个字符；留空则自动生成",
    "admin.addUser": "添加用户", "admin.created": "创建时间", "admin.actions": "操作", "admin.enabled": "已启用",
    "admin.disabled": "已停用", "admin.enable": "启用", "admin.disable": "停用", "admin.resetPassword": "重置密码",
    "admin.tokens": "令牌", "admin.disabledMsg": "用户已停用", "admin.enabledMsg": "用户已启用",
    "admin.newPasswordFor": "新密码：", "admin.passwordOf": "密码：", "admin.shownOnce": "只显示一次，请立即复制。",
    "admin.tokenLabel": "标签", "admin.expiresDays": "有效期（天）", "admin.createToken": "创建令牌",
    "admin.pickUser": "在用户行上选择“令牌”以查看和创建令牌。", "admin.tokenId": "编号",
    "admin.expires": "到期", "admin.revoked": "已吊销", "admin.live": "有效", "admin.noTokens": "没有令牌。",
    "admin.tokenRevoked": "令牌已吊销", "admin.tokenFor": "{user} 的令牌",
    "admin.stands": "标定台：参考校准", "admin.standsHint": "每次修改都保留历史；证书记载其所用的参考校准。",
    "admin.refCertificate": "参考证书", "admin.refDue": "到期日", "admin.refUncertainty": "不确定度（±°）",
    "admin.traceability": "溯源", "admin.save": "保存", "admin.saved": "已保存", "admin.history": "历史与状态",
    "admin.procedures": "规程", "admin.procedure": "规程", "admin.version": "版本", "admin.description": "说明",
    "admin.sha256": "SHA-256", "admin.newVersion": "新版本（规程文件，TOML）", "admin.addVersion": "添加版本",
    "admin.versionAdded": "规程版本已添加", "admin.noProcedures": "此服务器上没有可用的规程。",
    "role.operator": "操作员", "role.qa": "质量", "role.admin": "管理员",
    "qa.q": "编号或序列号", "qa.stands": "标定台", "qa.run": "运行", "qa.anyStand": "全部标定台",
    "fleet.title": "按探管型号统计", "fleet.model": "探管型号", "fleet.unknown": "未注明型号",
    "fleet.certificates": "份有效证书", "fleet.bias": "零偏 b (g)", "fleet.scale": "标度因数 k_ii",
    "fleet.misalignment": "安装误差 k_ij", "fleet.outliers": "离群值", "fleet.coefficient": "系数",
    "fleet.value": "值", "fleet.z": "修正 z 值", "fleet.noOutliers": "没有离群值。",
    "fleet.none": "尚无有效证书。", "fleet.link": "按探管型号统计",
    "fleet.rule": "中心：中位数；修正 z 值 0.6745·(x − 中位数)/MAD 超出 ±3.5 即为离群",
  },
};
for (const code of Object.keys(QA_STRINGS)) Object.assign(STRINGS[code], QA_STRINGS[code]);

const STORAGE_KEY = "rig.lang";
let current = localStorage.getItem(STORAGE_KEY)
  || ((navigator.language || "en").toLowerCase().startsWith("zh") ? "zh" : "en");
const listeners = new Set();

export function lang() { return current; }

export function t(key) {
  return (STRINGS[current] && STRINGS[current][key]) || STRINGS.en[key] || key;
}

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
  for (const button of document.querySelectorAll("[data-lang]")) {
    button.classList.toggle("active", button.dataset.lang === current);
    button.setAttribute("aria-pressed", String(button.dataset.lang === current));
  }
}
