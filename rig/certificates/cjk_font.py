"""A Chinese font the PDF can embed: Debian's Noto Sans CJK, subset and converted to TrueType outlines.

Why convert: reportlab embeds TrueType (glyf) fonts only, and Noto CJK ships PostScript (CFF) outlines,
which it refuses. fontTools subsets the font to the characters a certificate uses (a few hundred glyphs,
about 0.4 s) and turns the cubic outlines into quadratic ones (cu2qu), so the PDF carries the glyphs it
shows and reads the same on any machine. Without the font (fonts-noto-cjk not installed) the fallback is
reportlab's STSong-Light CID font, which the PDF names but does not embed (the reader supplies it).

Which font file is the caller's choice (rig.runner.certificate_files.cjk_font_file finds it): this module
looks for no file and opens none itself; fontTools opens the path it is given, lazily, reading only the
tables the subset needs (reading the 19 MB collection whole for each PDF would cost more than the subset).
"""

from __future__ import annotations

import hashlib
import io
import threading
from pathlib import Path

FAMILY = "Noto Sans CJK SC"
FALLBACK = "STSong-Light"
_lock = threading.RLock()
_registered: dict[str, str] = {}


def _simplified_index(path: Path) -> int:
    """The Simplified Chinese font's index in a collection (its glyph shapes are the mainland's)."""
    from fontTools.ttLib import TTCollection
    if path.suffix.lower() != ".ttc":
        return 0
    collection = TTCollection(str(path), lazy=True)
    for index, font in enumerate(collection.fonts):
        if "SC" in str(font["name"].getDebugName(1)):
            return index
    return 0


def _truetype_subset(path: Path, text: str) -> bytes:
    """The font subset to ``text``, with its CFF outlines turned into TrueType ones."""
    from fontTools import subset
    from fontTools.pens.cu2quPen import Cu2QuPen
    from fontTools.pens.ttGlyphPen import TTGlyphPen
    from fontTools.ttLib import TTFont, newTable

    font = TTFont(str(path), fontNumber=_simplified_index(path), lazy=True)
    options = subset.Options()
    options.notdef_outline = True
    options.layout_features = []
    options.hinting = False
    options.name_IDs = ["*"]
    subsetter = subset.Subsetter(options)
    subsetter.populate(text=text)
    subsetter.subset(font)
    if "CFF " in font:
        order = font.getGlyphOrder()
        glyphs = font.getGlyphSet()
        glyf = newTable("glyf")
        glyf.glyphOrder = order
        glyf.glyphs = {}
        for name in order:
            pen = TTGlyphPen(glyphs)
            glyphs[name].draw(Cu2QuPen(pen, 1.0, reverse_direction=True))
            glyf.glyphs[name] = pen.glyph()
        font["glyf"] = glyf
        font["loca"] = newTable("loca")
        del font["CFF "]
        for table in ("VORG", "VVAR"):
            if table in font:
                del font[table]
        maxp = font["maxp"]
        maxp.tableVersion = 0x00010000
        for field in ("maxTwilightPoints", "maxStorage", "maxFunctionDefs", "maxInstructionDefs",
                      "maxStackElements", "maxSizeOfInstructions", "maxComponentElements"):
            setattr(maxp, field, 0)
        maxp.maxZones = 1
        font["head"].glyphDataFormat = 0
        font["head"].indexToLocFormat = 0
        font["post"].formatType = 3.0
        font.sfntVersion = "\x00\x01\x00\x00"
    buffer = io.BytesIO()
    font.save(buffer)
    return buffer.getvalue()


def cjk_font(text: str, font_file: Path | None) -> str:
    """The name of a reportlab font that draws every character of ``text`` (registered on first use).

    The embedded subset of ``font_file`` (a Noto CJK collection, or another OpenType/TrueType font) when
    one is given, else the CID font STSong-Light.
    """
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.cidfonts import UnicodeCIDFont
    from reportlab.pdfbase.ttfonts import TTFont

    characters = "".join(sorted(set(text) | {chr(c) for c in range(32, 127)}))
    path = Path(font_file) if font_file is not None else None
    with _lock:
        if path is None:
            if FALLBACK not in _registered:
                pdfmetrics.registerFont(UnicodeCIDFont(FALLBACK))
                _registered[FALLBACK] = FALLBACK
            return FALLBACK
        key = hashlib.sha256(characters.encode("utf-8")).hexdigest()[:12]
        if key not in _registered:
            try:
                data = _truetype_subset(path, characters)
            except Exception:  # a font this code cannot convert: the CID font still draws the text
                return cjk_fallback()
            name = f"RigCJK-{key}"
            pdfmetrics.registerFont(TTFont(name, io.BytesIO(data)))
            _registered[key] = name
            if len(_registered) > 64:  # bound the memory of many different character sets
                _registered.pop(next(iter(_registered)))
        return _registered[key]


def cjk_fallback() -> str:
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.cidfonts import UnicodeCIDFont
    if FALLBACK not in _registered:
        pdfmetrics.registerFont(UnicodeCIDFont(FALLBACK))
        _registered[FALLBACK] = FALLBACK
    return FALLBACK
