"""A certificate's files: the JSON and PDF renderings written to a path, and the font a Chinese PDF embeds.

rig.certificates renders (text, bytes) and touches no file; writing them, and finding the system's CJK
font, is done here, on the floor that does I/O. The names are those the renderings had (write_json,
render_pdf), so callers that write a file only import them from here.
"""

from __future__ import annotations

import os
from pathlib import Path

from rig.certificates import pdf, render

#: Where fonts-noto-cjk puts the font; RIG_CJK_FONT may name another OpenType/TrueType collection.
CJK_FONT_CANDIDATES = ("/usr/share/fonts/opentype/noto/NotoSansCJK-Regular.ttc",
                       "/usr/share/fonts/opentype/noto/NotoSerifCJK-Regular.ttc")
CJK_FONT_ENV = "RIG_CJK_FONT"


def cjk_font_file() -> Path | None:
    """$RIG_CJK_FONT, else the first installed Noto CJK collection; None without one (the PDF then names
    reportlab's CID font, not embedded)."""
    for candidate in filter(None, (os.environ.get(CJK_FONT_ENV), *CJK_FONT_CANDIDATES)):
        if Path(candidate).is_file():
            return Path(candidate)
    return None


def write_json(certificate: dict, path: str | os.PathLike) -> Path:
    """The JSON rendering (rig.certificates.render.to_json) written to path, UTF-8."""
    target = Path(path)
    target.write_text(render.to_json(certificate), encoding="utf-8")
    return target


def render_pdf(certificate: dict, path: str | os.PathLike | None = None, *, lang: str = "en",
               stamp: dict | None = None) -> bytes:
    """The A4 PDF of a certificate as bytes, with the system's CJK font where it needs one (and written to
    ``path`` when given). lang: "en" or "zh". stamp: pdf.pdf_stamp() of its status now (None: no stamp)."""
    data = pdf.render_pdf(certificate, lang=lang, stamp=stamp, cjk_font_file=cjk_font_file())
    if path is not None:
        Path(path).write_bytes(data)
    return data
