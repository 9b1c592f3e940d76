"""The printable A4 certificate (reportlab): the 17025 items, results, Fig. 4 plots, tables, "Page n of N".

A rendering of the signed JSON, which stays the certificate of record (the PDF says so and prints the
signature's key id and value). Every page carries the number, the serial and "Page n of N": the
canvas keeps each page until the end, when N is known (the two-pass NumberedCanvas pattern).
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from xml.sax.saxutils import escape

from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import mm
from reportlab.pdfgen import canvas as pdf_canvas
from reportlab.platypus import Image, KeepTogether, Paragraph, SimpleDocTemplate, Spacer, Table, TableStyle

from rig.certificates.plots import error_plots_png

MARGIN = 18 * mm
_styles = getSampleStyleSheet()
BODY = ParagraphStyle("body", parent=_styles["BodyText"], fontSize=8.5, leading=10.5)
SMALL = ParagraphStyle("small", parent=BODY, fontSize=7, leading=8.5)
HEADING = ParagraphStyle("heading", parent=_styles["Heading2"], fontSize=11, spaceBefore=8, spaceAfter=4)
TITLE = ParagraphStyle("title", parent=_styles["Title"], fontSize=15, spaceAfter=4)


def _text(value) -> str:
    """Plain text safe for a Paragraph (escaped; characters Helvetica lacks replaced)."""
    text = "" if value is None else str(value)
    return escape(text.replace("\u2212", "-").replace("\u2026", "..."))


def _p(value, style=BODY) -> Paragraph:
    return Paragraph(_text(value), style)


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _numbered_canvas(header: str):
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
            self.setFont("Helvetica", 7.5)
            self.setFillColor(colors.HexColor("#444444"))
            self.drawString(MARGIN, height - 11 * mm, header)
            self.drawRightString(width - MARGIN, 10 * mm, f"Page {number} of {total}")
            self.drawString(MARGIN, 10 * mm, "The signed JSON form is the certificate of record.")

    return NumberedCanvas


def _table(rows, widths, header_rows: int = 1, font_size: float = 7.5) -> Table:
    table = Table(rows, colWidths=widths, repeatRows=header_rows, hAlign="LEFT")
    style = [
        ("FONT", (0, 0), (-1, -1), "Helvetica", font_size),
        ("GRID", (0, 0), (-1, -1), 0.25, colors.HexColor("#999999")),
        ("VALIGN", (0, 0), (-1, -1), "TOP"),
        ("TOPPADDING", (0, 0), (-1, -1), 1.5),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
    ]
    if header_rows:
        style += [("BACKGROUND", (0, 0), (-1, header_rows - 1), colors.HexColor("#e4e9f0")),
                  ("FONT", (0, 0), (-1, header_rows - 1), "Helvetica-Bold", font_size)]
    table.setStyle(TableStyle(style))
    return table


def _details(cert: dict) -> list:
    item, stand, method = cert.get("item") or {}, cert.get("stand") or {}, cert.get("method") or {}
    temperature = (cert.get("conditions") or {}).get("temperature_c")
    authorised = cert.get("authorised_by") or {}
    rows = [
        ("Certificate number", cert.get("number")),
        ("Issued", cert.get("issued_at")),
        ("Date of calibration", cert.get("calibration_date")),
        ("Laboratory", (cert.get("laboratory") or {}).get("name")),
        ("Item calibrated", f"probe serial {item.get('probe_serial')}, model {item.get('model') or '-'}: "
                            f"{item.get('description') or ''}"),
        ("Calibration stand", f"{stand.get('id')} ({stand.get('name') or '-'}, {stand.get('model') or '-'}), "
                              f"attitude accuracy +/-{_fmt(stand.get('attitude_accuracy_deg'), 3)} deg"),
        ("Stand traceability", f"{stand.get('traceability') or '-'}; reference certificate "
                               f"{stand.get('reference_certificate') or '-'}, due {stand.get('reference_due_date') or '-'}"),
        ("Method", method.get("procedure")),
        ("Error model", f"{method.get('model')} version {method.get('model_version')}: "
                        f"{method.get('model_description') or ''}"),
        ("Calibration sequence", f"{method.get('sequence_name')}, sha256 {method.get('sequence_sha256')}"),
        ("Verification sequence", method.get("verification_sequence") or "none"),
        ("Software", f"{method.get('software')} {method.get('software_version')} "
                     f"(certificate by {method.get('certificate_software_version')})"),
        ("Operator", cert.get("operator")),
        ("Environmental conditions",
         "temperature not recorded" if not temperature else
         f"probe temperature {temperature['mean']:.1f} degC (range {temperature['min']:.1f} to "
         f"{temperature['max']:.1f} degC over {temperature['readings']} poses)"),
        ("Valid for temperatures", _validity_text(cert.get("validity") or {})),
        ("Authorised by", f"{authorised.get('name')}" + (f" ({authorised['role']})" if authorised.get("role") else "")
                          + f", {authorised.get('at')}"),
        ("Run", f"run {(cert.get('run') or {}).get('id')}, readings "
                f"{(cert.get('run') or {}).get('first_reading_at')} to {(cert.get('run') or {}).get('last_reading_at')}"),
    ]
    supersedes = cert.get("supersedes")
    if supersedes:
        rows.append(("Supersedes", f"certificate {supersedes.get('number')}: {supersedes.get('reason')}"))
    return [_table([[_p(k, SMALL), _p(v, SMALL)] for k, v in rows], [42 * mm, 132 * mm], header_rows=0)]


def _validity_text(validity: dict) -> str:
    span = validity.get("temperature_range_c")
    where = "not stated" if not span else f"{span[0]:.1f} to {span[1]:.1f} degC"
    return f"{where}: {validity.get('basis', '-')}"


def _results(cert: dict) -> list:
    verification = cert.get("verification") or {}
    uncertainty = cert.get("uncertainty") or {}
    rule = cert.get("decision_rule") or {}
    rows = [["Quantity", "max |error| (deg)", "RMS error (deg)", "U, k=2 (deg)", "limit (deg)", "points"]]
    quantities = [("inclination", "inclination_error_deg", "max_inclination_error_deg"),
                  ("toolface", "toolface_error_deg", "max_toolface_error_deg")]
    if verification.get("azimuth_error_deg"):
        quantities.append(("azimuth", "azimuth_error_deg", "max_azimuth_error_deg"))
    for label, key, limit_key in quantities:
        stats = verification.get(key) or {}
        u = (uncertainty.get(label) or {}).get("expanded_deg")
        rows.append([label, _fmt(stats.get("max_abs")), _fmt(stats.get("rms")), _fmt(u, 3),
                     _fmt(rule.get(limit_key), 2), _fmt(stats.get("count"))])
    result = str(cert.get("result", "")).upper()
    colour = "#1a7f37" if result == "PASS" else "#b22222"
    story = [
        Paragraph(f'Result: <font color="{colour}"><b>{_text(result)}</b></font>', HEADING),
        _table(rows, [30 * mm, 30 * mm, 28 * mm, 26 * mm, 24 * mm, 18 * mm]),
        Spacer(1, 3),
        _p(f"Decision rule: {rule.get('text', '-')}", SMALL),
        _p(f"Uncertainty: {uncertainty.get('method', '-')}", SMALL),
    ]
    if verification.get("points"):
        image = Image(io.BytesIO(error_plots_png(verification)), width=174 * mm, height=72.5 * mm)
        story += [Spacer(1, 4), image,
                  _p("Fig. 4-style verification errors at poses not used by the fit; dashed: the decision "
                     "rule's limits.", SMALL)]
    return story


def _coefficients(cert: dict) -> list:
    solution = cert.get("coefficients") or {}
    rows = [["Coefficient", "value", "standard error"]]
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
    return [Paragraph("Coefficients (YAN 2017, eq. 5)", HEADING), _table(rows, [30 * mm, 50 * mm, 35 * mm]),
            Spacer(1, 2), _p(note, SMALL)]


def _readings(cert: dict) -> list:
    unit = (cert.get("units") or {}).get("acceleration", "g")
    rows = [["pos", "incl. (deg)", "toolface (deg)", f"ax ({unit})", f"ay ({unit})", f"az ({unit})",
             "std x", "std y", "std z", "n", "rej", "T (degC)"]]
    for r in cert.get("readings") or []:
        rows.append([_fmt(r.get("position")), _fmt(r.get("inclination_deg"), 2), _fmt(r.get("toolface_deg"), 2),
                     _fmt(r.get("ax"), 6), _fmt(r.get("ay"), 6), _fmt(r.get("az"), 6),
                     *[("-" if r.get(k) is None else f"{r[k]:.1e}") for k in ("ax_std", "ay_std", "az_std")],
                     _fmt(r.get("count")), _fmt(r.get("rejected_count")), _fmt(r.get("temperature_c"), 1)])
    widths = [9 * mm, 15 * mm, 17 * mm, 18 * mm, 18 * mm, 18 * mm, 13 * mm, 13 * mm, 13 * mm, 9 * mm, 8 * mm, 13 * mm]
    return [Paragraph("Calibration readings (mean of n samples at each pose)", HEADING),
            _table(rows, widths, font_size=6.5)]


def _verification_points(cert: dict) -> list:
    points = (cert.get("verification") or {}).get("points") or []
    if not points:
        return []
    rows = [["pos", "stand incl. (deg)", "stand toolface (deg)", "calc. incl. (deg)", "calc. toolface (deg)",
             "incl. error (deg)", "toolface error (deg)"]]
    for p in points:
        rows.append([_fmt(p.get("position")), _fmt(p.get("inclination_deg"), 2), _fmt(p.get("toolface_deg"), 2),
                     _fmt(p.get("calc_inclination_deg"), 3), _fmt(p.get("calc_toolface_deg"), 3),
                     _fmt(p.get("inclination_error_deg"), 4), _fmt(p.get("toolface_error_deg"), 4)])
    return [Paragraph(f"Verification points ({_text((cert.get('verification') or {}).get('sequence'))})", HEADING),
            _table(rows, [10 * mm] + [26 * mm] * 6, font_size=6.5)]


def _signature(cert: dict) -> list:
    block = cert.get("signature") or {}
    value = block.get("value", "(unsigned)")
    lines = [f"Algorithm: {block.get('algorithm', '-')}", f"Key id (sha256 of the public key): {block.get('key_id', '-')}",
             f"Public key (base64): {block.get('public_key', '-')}", f"Signature (base64): {value}",
             "Check the JSON form offline: rig certificates verify FILE (or python -m rig.certificates.signing FILE)."]
    story = [Paragraph("Signature", HEADING)] + [_p(line, SMALL) for line in lines]
    story += [Spacer(1, 4)] + [_p(statement, SMALL) for statement in cert.get("statements") or []]
    return [KeepTogether(story)]


def render_pdf(certificate: dict, path: str | os.PathLike | None = None) -> bytes:
    """The A4 PDF of a certificate as bytes (and written to ``path`` when given)."""
    buffer = io.BytesIO()
    header = f"{certificate.get('title', 'Calibration certificate')}  |  {certificate.get('number')}  |  " \
             f"probe {certificate.get('probe_serial')}"
    document = SimpleDocTemplate(buffer, pagesize=A4, leftMargin=MARGIN, rightMargin=MARGIN, topMargin=16 * mm,
                                 bottomMargin=16 * mm, title=f"Calibration certificate {certificate.get('number')}",
                                 author=(certificate.get("laboratory") or {}).get("name", "rig"),
                                 subject=f"probe {certificate.get('probe_serial')}")
    story = [Paragraph(_text(certificate.get("title", "Calibration certificate")), TITLE),
             _p(f"Certificate {certificate.get('number')} for probe {certificate.get('probe_serial')}", HEADING)]
    story += _details(certificate) + _results(certificate) + _coefficients(certificate)
    story += _readings(certificate) + _verification_points(certificate) + _signature(certificate)
    document.build(story, canvasmaker=_numbered_canvas(_text(header).replace("&amp;", "&")))
    data = buffer.getvalue()
    if path is not None:
        Path(path).write_bytes(data)
    return data
