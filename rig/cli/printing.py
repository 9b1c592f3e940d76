"""What the CLI prints of stored text: control characters shown as escapes, never sent to the terminal raw.

A serial, an operator's name or a reason comes from a scanner, a form or a file; an ESC or a newline in
it must not redraw the operator's terminal or forge a line of output.
"""

from __future__ import annotations


def escape(value) -> str:
    """The text with every non-printable character written as a Python-style escape (\\x1b, \\n, \\x00)."""
    text = "" if value is None else str(value)
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in text)
