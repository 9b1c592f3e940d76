"""Printing what came from outside (a certificate, a serial, a name) without letting it drive the terminal.

A control character in a printed field can clear the screen, move the cursor, rewrite the line before it
(a CR), or reorder what is shown (the bidirectional overrides): an ESC sequence in an operator name could
make `rig certificates show` print a PASS that is not there. Every CLI printer passes such text through
escape() (or json_text() for --json), which writes control and format characters as visible escapes
(\\x1b, \\n, \\u202e) and leaves everything else, Chinese included, as it is.
"""

from __future__ import annotations

import json
import unicodedata

#: Unicode categories written as escapes: controls, format characters (bidi overrides, zero-width
#: characters), line and paragraph separators, unassigned and private-use code points, lone surrogates.
_ESCAPED_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cn", "Co", "Cs"})
_SHORT = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _needs_escape(character: str) -> bool:
    return unicodedata.category(character) in _ESCAPED_CATEGORIES


def _escape_char(character: str) -> str:
    if character in _SHORT:
        return _SHORT[character]
    code = ord(character)
    if code < 0x100:
        return f"\\x{code:02x}"
    if code < 0x10000:
        return f"\\u{code:04x}"
    return f"\\U{code:08x}"


def escape(value) -> str:
    """str(value) with every control or format character written as a visible escape (None -> "None")."""
    text = value if isinstance(value, str) else str(value)
    if text.isprintable():  # the common case: nothing to do (isprintable is False for all the escaped ones)
        return text
    return "".join(_escape_char(ch) if _needs_escape(ch) else ch for ch in text)


def _json_escape_char(character: str) -> str:
    code = ord(character)
    if code < 0x10000:
        return f"\\u{code:04x}"
    code -= 0x10000  # a UTF-16 surrogate pair, as JSON writes code points beyond the BMP
    return f"\\u{0xD800 + (code >> 10):04x}\\u{0xDC00 + (code & 0x3FF):04x}"


def json_text(value, **options) -> str:
    """json.dumps (ensure_ascii False, so Chinese stays readable) with control and format characters as \\u
    escapes: they can only occur inside JSON strings, where a \\u escape means the same character, so the
    output is the same JSON value and safe on a terminal."""
    text = json.dumps(value, ensure_ascii=False, **options)
    if text.isprintable():
        return text
    return "".join(_json_escape_char(ch) if ch not in "\n " and _needs_escape(ch) else ch for ch in text)
