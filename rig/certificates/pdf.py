"""The printable A4 certificate (reportlab): the 17025 items, results, Fig. 4 plots, tables, "Page n of N".

A rendering of the signed JSON, which stays the certificate of record (the PDF says so and prints the
signature's key id and value). Every page carries the number, the serial and "Page n of N": the
canvas keeps each page until the end, when N is known (the two-pass NumberedCanvas pattern).

In English or Chinese (`lang="zh"`: titled 校准证书, labels and the shipped fixed texts translated, the
CJK font embedded: rig.certificates.cjk_font); free text from the record (names, reasons) is printed
as it is. A status stamp (`stamp`, from `pdf_stamp` at download time: REVOKED, or SUPERSEDED BY
<number>) goes on every page, while the signed JSON it renders never changes.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from xml.sax.saxutils import escape

from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import mm
from reportlab.pdfgen import canvas as pdf_canvas
from reportlab.platypus import Image, KeepTogether, Paragraph, SimpleDocTemplate, Spacer, Table, TableStyle

from rig.certificates import content
from rig.certificates.cjk_font import cjk_font
from rig.certificates.plots import error_plots_png
from rig.errors import InvalidInput

MARGIN = 18 * mm
_styles = getSampleStyleSheet()
BODY = ParagraphStyle("body", parent=_styles["BodyText"], fontSize=8.5, leading=10.5)
SMALL = ParagraphStyle("small", parent=BODY, fontSize=7, leading=8.5)
HEADING = ParagraphStyle("heading", parent=_styles["Heading2"], fontSize=11, spaceBefore=8, spaceAfter=4)
TITLE = ParagraphStyle("title", parent=_styles["Title"], fontSize=15, spaceAfter=4)
STAMP_RED = colors.HexColor("#c0161b")

#: Label -> Chinese. The English label is the key, so the English PDF reads as it always has.
ZH = {
    "Calibration certificate": "校准证书",
    "Certificate {number} for probe {serial}": "证书 {number}，探管 {serial}",
    "Certificate number": "证书编号", "Issued": "签发时间", "Date of calibration": "校准日期",
    "Laboratory": "实验室", "Item calibrated": "被校准物品",
    "probe serial {serial}; model: {model}; {description}": "探管序列号 {serial}；型号：{model}；{description}",
    "not stated": "未注明",
    "Calibration stand": "标定台", "attitude accuracy": "姿态准确度", "Stand traceability": "标定台溯源",
    "reference certificate": "参考证书", "due": "到期", "reference record": "参考记录",
    "Method": "方法", "Error model": "误差模型", "version": "版本", "Calibration sequence": "标定序列",
    "Verification sequence": "验证序列", "none": "无", "Software": "软件", "certificate by": "证书生成",
    "Operator": "操作员", "Environmental conditions": "环境条件", "temperature not recorded": "未记录温度",
    "probe temperature {mean} degC (range {low} to {high} degC over {count} poses)":
        "探管温度 {mean} °C（{count} 个位置，范围 {low} 至 {high} °C）",
    "Valid for temperatures": "适用温度", "{low} to {high} degC": "{low} 至 {high} °C",
    "Authorised by": "批准人", "Run": "运行",
    "run {id}, readings {first} to {last}": "运行 {id}，读数时间 {first} 至 {last}",
    "Supersedes": "取代", "certificate {number}: {reason}": "证书 {number}：{reason}",
    "Result": "结果", "PASS": "合格", "FAIL": "不合格",
    "Quantity": "量", "max |error| (deg)": "最大 |误差| (°)", "RMS error (deg)": "均方根误差 (°)",
    "U, k=2 (deg)": "U, k=2 (°)", "limit (deg)": "限值 (°)", "points": "点数",
    "inclination": "倾角", "toolface": "工具面向角", "azimuth": "方位角",
    "Decision rule": "判定规则", "Uncertainty": "不确定度",
    "Fig. 4-style verification errors at poses not used by the fit; dashed: the decision rule's limits.":
        "验证误差（图 4 形式），验证位置未参与拟合；虚线：判定规则限值。",
    "Coefficients (YAN 2017, eq. 5)": "系数（YAN 2017，式 5）", "Coefficient": "系数", "value": "值",
    "standard error": "标准误差",
    "Calibration readings (mean of n samples at each pose)": "标定读数（每个位置 n 个采样的均值）",
    "Verification readings (mean of n samples at each pose the fit did not use)":
        "验证读数（拟合未使用的各位置 n 个采样的均值）",
    "pos": "位置", "incl. (deg)": "倾角 (°)", "toolface (deg)": "工具面向角 (°)", "n": "n", "rej": "剔除",
    "Verification points": "验证点", "stand incl. (deg)": "标定台倾角 (°)",
    "stand toolface (deg)": "标定台工具面向角 (°)", "calc. incl. (deg)": "计算倾角 (°)",
    "calc. toolface (deg)": "计算工具面向角 (°)", "incl. error (deg)": "倾角误差 (°)",
    "toolface error (deg)": "工具面向角误差 (°)",
    "Signature": "签名", "Algorithm": "算法", "Key id (sha256 of the public key)": "密钥标识（公钥的 sha256）",
    "Public key (base64)": "公钥 (base64)", "Signature (base64)": "签名值 (base64)",
    "Check the JSON form offline: rig certificates verify FILE (or python -m rig.certificates.signing FILE).":
        "可离线校验 JSON 形式：rig certificates verify FILE（或 python -m rig.certificates.signing FILE）。",
    "Page {n} of {total}": "第 {n} 页，共 {total} 页",
    "The signed JSON form is the certificate of record.": "签名的 JSON 形式为本证书的正式记录。",
    "REVOKED": "已撤销 REVOKED", "SUPERSEDED BY {number}": "已被 {number} 取代 SUPERSEDED BY {number}",
    "revoked {at}: {reason}": "撤销于 {at}：{reason}",
    # the fixed texts the certificate body carries (rig.certificates.content)
    content.TITLE: "校准证书：钻孔测斜探管三轴加速度计",
    "triaxial MEMS accelerometer of a measurement-while-drilling survey probe": "随钻测量探管的三轴 MEMS 加速度计",
    content.UNCERTAINTY_METHOD: (
        "GUM (JCGM 100)：u_c = sqrt(u_v^2 + u_s^2)，U = k*u_c，k = 2（包含概率约 95 %）。u_v 为验证位置上的角度误差"
        "均方根（A 类：探管噪声、残余模型误差以及标定台在拟合未使用位置上的姿态误差）；u_s = a/sqrt(3) 为标定台姿态"
        "准确度 ±a 按矩形分布（B 类）。标定台误差在两项中都计入，偏于安全。"),
    content.DEFAULT_STATEMENTS[0]: "结果仅对所校准的物品在接收状态和所述条件下有效。",
    content.DEFAULT_STATEMENTS[1]: "未经许可不得部分复制本证书。签名覆盖 JSON 形式；PDF 为其呈现。",
}


class _Language:
    """Labels and fonts of one rendering: English with Helvetica, or Chinese with the embedded CJK font."""

    def __init__(self, lang: str, certificate: dict, stamp: dict | None, cjk_font_file: Path | None):
        if lang not in ("en", "zh"):
            raise InvalidInput(f"language {lang!r} is not one of en, zh")
        self.lang = lang
        text = json.dumps(certificate, ensure_ascii=False) + json.dumps(stamp or {}, ensure_ascii=False)
        needs_cjk = lang == "zh" or any(ord(ch) > 255 and ch not in "\u2212\u2026" for ch in text)
        if needs_cjk:
            used = text + ("".join(ZH.values()) if lang == "zh" else "")
            self.font = self.bold = cjk_font(used, cjk_font_file)
        else:
            self.font, self.bold = "Helvetica", "Helvetica-Bold"
        self.body = ParagraphStyle("body-" + lang, parent=BODY, fontName=self.font)
        self.small = ParagraphStyle("small-" + lang, parent=SMALL, fontName=self.font)
        self.heading = ParagraphStyle("heading-" + lang, parent=HEADING, fontName=self.bold)
        self.title = ParagraphStyle("title-" + lang, parent=TITLE, fontName=self.bold)

    def t(self, text: str, **values) -> str:
        """The label (or known fixed text) in this language, with {values} filled in."""
        template = ZH.get(text, text) if self.lang == "zh" else text
        return template.format(**values) if values else template


def _text(value) -> str:
    """Plain text safe for a Paragraph (escaped; characters Helvetica lacks replaced)."""
    text = "" if value is None else str(value)
    return escape(text.replace("\u2212", "-").replace("\u2026", "..."))


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def pdf_stamp(status: dict) -> dict | None:
    """What a certificate's PDF must say across every page now, from its certificate_status row (with
    superseded_by_number, rig.store.chain_numbers): revoked, superseded by a number, or nothing (valid)."""
    if status.get("status") == "revoked":
        return {"kind": "revoked", "at": status.get("revoked_at"), "reason": status.get("revoke_reason")}
    if status.get("status") == "superseded":
        return {"kind": "superseded", "number": status.get("superseded_by_number") or status.get("superseded_by")}
    return None


def _stamp_words(stamp: dict | None, lang: _Language) -> tuple[str, str] | None:
    """(the stamp's big words, its small line) in the rendering's language."""
    if not stamp:
        return None
    if stamp["kind"] == "revoked":
        return lang.t("REVOKED"), lang.t("revoked {at}: {reason}", at=stamp.get("at") or "-",
                                         reason=stamp.get("reason") or "-")
    return lang.t("SUPERSEDED BY {number}", number=stamp.get("number") or "-"), ""


def _numbered_canvas(header: str, lang: _Language, stamp: dict | None):
    words = _stamp_words(stamp, lang)

    class NumberedCanvas(pdf_canvas.Canvas):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self._pages: list[dict] = []

        def showPage(self):  # noqa: N802 (reportlab's name)
            self._pages.append(dict(self.__dict__))
            self._startPage()

        def save(self):
            total = len(self._pages)
            for number, state in enumerate(self._pages, start=1):
                self.__dict__.update(state)
                self._decorate(number, total)
                super().showPage()
            super().save()

        def _decorate(self, number: int, total: int):
            width, height = A4
            self.setFont(lang.font, 7.5)
            self.setFillColor(colors.HexColor("#444444"))
            self.drawString(MARGIN, height - 11 * mm, header)
            self.drawRightString(width - MARGIN, 10 * mm, lang.t("Page {n} of {total}", n=number, total=total))
            self.drawString(MARGIN, 10 * mm, lang.t("The signed JSON form is the certificate of record."))
            if words:
                self._stamp(*words)

        def _stamp(self, big: str, line: str):
            """The status across the page (diagonal, translucent) and in a red band at its top."""
            width, height = A4
            self.saveState()
            self.setFillColor(STAMP_RED)
            self.rect(0, height - 7 * mm, width, 7 * mm, stroke=0, fill=1)
            self.setFillColor(colors.white)
            self.setFont(lang.bold, 9)
            self.drawCentredString(width / 2, height - 5 * mm, f"{big}   {line}".strip()[:160])
            self.setFillColor(STAMP_RED)
            self.setFillAlpha(0.18)
            self.translate(width / 2, height / 2)
            self.rotate(40)
            size = min(64.0, 1.6 * width / max(len(big), 1))
            self.setFont(lang.bold, size)
            self.drawCentredString(0, -size / 3, big)
            self.restoreState()

    return NumberedCanvas


def _table(rows, widths, lang: _Language, header_rows: int = 1, font_size: float = 7.5) -> Table:
    table = Table(rows, colWidths=widths, repeatRows=header_rows, hAlign="LEFT")
    style = [
        ("FONT", (0, 0), (-1, -1), lang.font, font_size),
        ("GRID", (0, 0), (-1, -1), 0.25, colors.HexColor("#999999")),
        ("VALIGN", (0, 0), (-1, -1), "TOP"),
        ("TOPPADDING", (0, 0), (-1, -1), 1.5),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
    ]
    if header_rows:
        style += [("BACKGROUND", (0, 0), (-1, header_rows - 1), colors.HexColor("#e4e9f0")),
                  ("FONT", (0, 0), (-1, header_rows - 1), lang.bold, font_size)]
    table.setStyle(TableStyle(style))
    return table


def _details(cert: dict, lang: _Language) -> list:
    t = lang.t
    item, stand, method = cert.get("item") or {}, cert.get("stand") or {}, cert.get("method") or {}
    temperature = (cert.get("conditions") or {}).get("temperature_c")
    authorised = cert.get("authorised_by") or {}
    run = cert.get("run") or {}
    reference = f"{t('reference certificate')} {stand.get('reference_certificate') or '-'}, " \
                f"{t('due')} {stand.get('reference_due_date') or '-'}"
    if stand.get("reference_id") is not None:
        reference += f" ({t('reference record')} #{stand['reference_id']}, {stand.get('reference_recorded_at') or '-'})"
    rows = [
        (t("Certificate number"), cert.get("number")),
        (t("Issued"), cert.get("issued_at")),
        (t("Date of calibration"), cert.get("calibration_date")),
        (t("Laboratory"), (cert.get("laboratory") or {}).get("name")),
        (t("Item calibrated"), t("probe serial {serial}; model: {model}; {description}",
                                 serial=item.get("probe_serial"), model=item.get("model") or t("not stated"),
                                 description=t(item.get("description") or ""))),
        (t("Calibration stand"), f"{stand.get('id')} ({stand.get('name') or '-'}, {stand.get('model') or '-'}), "
                                 f"{t('attitude accuracy')} +/-{_fmt(stand.get('attitude_accuracy_deg'), 3)} deg"),
        (t("Stand traceability"), f"{stand.get('traceability') or '-'}; {reference}"),
        (t("Method"), t(method.get("procedure") or "")),
        (t("Error model"), f"{method.get('model')} {t('version')} {method.get('model_version')}: "
                           f"{method.get('model_description') or ''}"),
        (t("Calibration sequence"), f"{method.get('sequence_name')}, sha256 {method.get('sequence_sha256')}"),
        (t("Verification sequence"), method.get("verification_sequence") or t("none")),
        (t("Software"), f"{method.get('software')} {method.get('software_version')} "
                        f"({t('certificate by')} {method.get('certificate_software_version')})"),
        (t("Operator"), cert.get("operator")),
        (t("Environmental conditions"),
         t("temperature not recorded") if not temperature else
         t("probe temperature {mean} degC (range {low} to {high} degC over {count} poses)",
           mean=f"{temperature['mean']:.1f}", low=f"{temperature['min']:.1f}", high=f"{temperature['max']:.1f}",
           count=temperature["readings"])),
        (t("Valid for temperatures"), _validity_text(cert.get("validity") or {}, lang)),
        (t("Authorised by"), f"{authorised.get('name')}" + (f" ({authorised['role']})" if authorised.get("role") else "")
                             + f", {authorised.get('at')}"),
        (t("Run"), t("run {id}, readings {first} to {last}", id=run.get("id"), first=run.get("first_reading_at"),
                     last=run.get("last_reading_at"))),
    ]
    supersedes = cert.get("supersedes")
    if supersedes:
        rows.append((t("Supersedes"), t("certificate {number}: {reason}", number=supersedes.get("number"),
                                        reason=supersedes.get("reason"))))
    return [_table([[Paragraph(_text(k), lang.small), Paragraph(_text(v), lang.small)] for k, v in rows],
                   [42 * mm, 132 * mm], lang, header_rows=0)]


def _validity_text(validity: dict, lang: _Language) -> str:
    span = validity.get("temperature_range_c")
    where = lang.t("not stated") if not span else lang.t("{low} to {high} degC", low=f"{span[0]:.1f}",
                                                          high=f"{span[1]:.1f}")
    return f"{where}: {validity.get('basis', '-')}"


def _results(cert: dict, lang: _Language) -> list:
    t = lang.t
    verification = cert.get("verification") or {}
    uncertainty = cert.get("uncertainty") or {}
    rule = cert.get("decision_rule") or {}
    rows = [[t("Quantity"), t("max |error| (deg)"), t("RMS error (deg)"), t("U, k=2 (deg)"), t("limit (deg)"),
             t("points")]]
    quantities = [("inclination", "inclination_error_deg", "max_inclination_error_deg"),
                  ("toolface", "toolface_error_deg", "max_toolface_error_deg")]
    if verification.get("azimuth_error_deg"):
        quantities.append(("azimuth", "azimuth_error_deg", "max_azimuth_error_deg"))
    for label, key, limit_key in quantities:
        stats = verification.get(key) or {}
        u = (uncertainty.get(label) or {}).get("expanded_deg")
        rows.append([t(label), _fmt(stats.get("max_abs")), _fmt(stats.get("rms")), _fmt(u, 3),
                     _fmt(rule.get(limit_key), 2), _fmt(stats.get("count"))])
    result = str(cert.get("result", "")).upper()
    colour = "#1a7f37" if result == "PASS" else "#b22222"
    story = [
        Paragraph(f'{_text(t("Result"))}: <font color="{colour}"><b>{_text(t(result))}</b></font>', lang.heading),
        _table(rows, [30 * mm, 30 * mm, 28 * mm, 26 * mm, 24 * mm, 18 * mm], lang),
        Spacer(1, 3),
        Paragraph(_text(f"{t('Decision rule')}: {rule.get('text', '-')}"), lang.small),
        Paragraph(_text(f"{t('Uncertainty')}: {t(uncertainty.get('method', '-'))}"), lang.small),
    ]
    if verification.get("points"):
        image = Image(io.BytesIO(error_plots_png(verification)), width=174 * mm, height=72.5 * mm)
        story += [Spacer(1, 4), image,
                  Paragraph(_text(t("Fig. 4-style verification errors at poses not used by the fit; dashed: the "
                                    "decision rule's limits.")), lang.small)]
    return story


def _coefficients(cert: dict, lang: _Language) -> list:
    t = lang.t
    solution = cert.get("coefficients") or {}
    rows = [[t("Coefficient"), t("value"), t("standard error")]]
    for name, entry in (solution.get("coefficients") or {}).items():
        error = entry.get("standard_error")
        rows.append([name, f"{entry.get('value'):+.10e}", "-" if error is None else f"{error:.3e}"])
    unit = solution.get("unit", "g")
    note = (f"Model {solution.get('model')} v{solution.get('model_version')}; {solution.get('convention', '')}; "
            f"g0 = {solution.get('g0')} {unit}. k dimensionless, b in units of g0.")
    residuals = (cert.get("residuals") or {}).get("rms") or {}
    if residuals:
        note += " RMS fit residual per axis (" + unit + "): " + ", ".join(
            f"{axis} {value:.2e}" for axis, value in residuals.items() if value is not None) + "."
    return [Paragraph(_text(t("Coefficients (YAN 2017, eq. 5)")), lang.heading),
            _table(rows, [30 * mm, 50 * mm, 35 * mm], lang), Spacer(1, 2), Paragraph(_text(note), lang.small)]


def _readings(cert: dict, lang: _Language) -> list:
    """Two tables: the calibration readings the fit used, and the verification readings (own positions)."""
    t = lang.t
    unit = (cert.get("units") or {}).get("acceleration", "g")
    readings = cert.get("readings") or []
    story = []
    verification_sequence = (cert.get("verification") or {}).get("sequence")
    for calibration, title in ((True, "Calibration readings (mean of n samples at each pose)"),
                               (False, "Verification readings (mean of n samples at each pose the fit did not use)")):
        # a reading's phase is "calibration" or the name of the verification sequence it belongs to
        chosen = [r for r in readings if ((r.get("phase") or "calibration") == "calibration") == calibration]
        if not chosen:
            continue
        if not calibration and verification_sequence:
            title_text = f"{_text(t(title))} ({_text(verification_sequence)})"
        else:
            title_text = _text(t(title))
        rows = [[t("pos"), t("incl. (deg)"), t("toolface (deg)"), f"ax ({unit})", f"ay ({unit})", f"az ({unit})",
                 "std x", "std y", "std z", t("n"), t("rej"), "T (degC)"]]
        for r in chosen:
            rows.append([_fmt(r.get("position")), _fmt(r.get("inclination_deg"), 2), _fmt(r.get("toolface_deg"), 2),
                         _fmt(r.get("ax"), 6), _fmt(r.get("ay"), 6), _fmt(r.get("az"), 6),
                         *[("-" if r.get(k) is None else f"{r[k]:.1e}") for k in ("ax_std", "ay_std", "az_std")],
                         _fmt(r.get("count")), _fmt(r.get("rejected_count")), _fmt(r.get("temperature_c"), 1)])
        widths = [9 * mm, 15 * mm, 17 * mm, 18 * mm, 18 * mm, 18 * mm, 13 * mm, 13 * mm, 13 * mm, 9 * mm, 8 * mm,
                  13 * mm]
        story += [Paragraph(title_text, lang.heading), _table(rows, widths, lang, font_size=6.5)]
    return story


def _verification_points(cert: dict, lang: _Language) -> list:
    t = lang.t
    points = (cert.get("verification") or {}).get("points") or []
    if not points:
        return []
    rows = [[t("pos"), t("stand incl. (deg)"), t("stand toolface (deg)"), t("calc. incl. (deg)"),
             t("calc. toolface (deg)"), t("incl. error (deg)"), t("toolface error (deg)")]]
    for p in points:
        rows.append([_fmt(p.get("position")), _fmt(p.get("inclination_deg"), 2), _fmt(p.get("toolface_deg"), 2),
                     _fmt(p.get("calc_inclination_deg"), 3), _fmt(p.get("calc_toolface_deg"), 3),
                     _fmt(p.get("inclination_error_deg"), 4), _fmt(p.get("toolface_error_deg"), 4)])
    sequence = _text((cert.get("verification") or {}).get("sequence"))
    return [Paragraph(f"{_text(t('Verification points'))} ({sequence})", lang.heading),
            _table(rows, [10 * mm] + [26 * mm] * 6, lang, font_size=6.5)]


def _signature(cert: dict, lang: _Language) -> list:
    t = lang.t
    block = cert.get("signature") or {}
    value = block.get("value", "(unsigned)")
    lines = [f"{t('Algorithm')}: {block.get('algorithm', '-')}",
             f"{t('Key id (sha256 of the public key)')}: {block.get('key_id', '-')}",
             f"{t('Public key (base64)')}: {block.get('public_key', '-')}", f"{t('Signature (base64)')}: {value}",
             t("Check the JSON form offline: rig certificates verify FILE (or python -m rig.certificates.signing FILE).")]
    story = [Paragraph(_text(t("Signature")), lang.heading)] + [Paragraph(_text(line), lang.small) for line in lines]
    story += [Spacer(1, 4)] + [Paragraph(_text(t(statement)), lang.small) for statement in cert.get("statements") or []]
    return [KeepTogether(story)]


def render_pdf(certificate: dict, *, lang: str = "en", stamp: dict | None = None,
               cjk_font_file: Path | None = None) -> bytes:
    """The A4 PDF of a certificate as bytes.

    lang: "en" or "zh". stamp: pdf_stamp() of its status now (None: valid, no stamp). cjk_font_file: the
    font whose subset a Chinese PDF embeds (rig.runner.certificate_files finds it; None: the CID font
    reportlab names but does not embed).
    """
    language = _Language(lang, certificate, stamp, cjk_font_file)
    t = language.t
    title = t(certificate.get("title") or "Calibration certificate")
    if lang == "zh":
        title = ZH["Calibration certificate"]  # the Chinese certificate is titled 校准证书
    header = f"{title}  |  {certificate.get('number')}  |  {certificate.get('probe_serial')}"
    document = SimpleDocTemplate(buffer := io.BytesIO(), pagesize=A4, leftMargin=MARGIN, rightMargin=MARGIN,
                                 topMargin=16 * mm, bottomMargin=16 * mm,
                                 title=f"{t('Calibration certificate')} {certificate.get('number')}",
                                 author=(certificate.get("laboratory") or {}).get("name", "rig"),
                                 subject=f"probe {certificate.get('probe_serial')}")
    story = [Paragraph(_text(title), language.title)]
    if lang == "zh":
        story.append(Paragraph(_text(t(content.TITLE)), language.body))
    story.append(Paragraph(_text(t("Certificate {number} for probe {serial}", number=certificate.get("number"),
                                   serial=certificate.get("probe_serial"))), language.heading))
    story += _details(certificate, language) + _results(certificate, language) + _coefficients(certificate, language)
    story += _readings(certificate, language) + _verification_points(certificate, language)
    story += _signature(certificate, language)
    document.build(story, canvasmaker=_numbered_canvas(header, language, stamp))
    return buffer.getvalue()
