"""The Content-Disposition of a download, safe for any file name (RFC 6266 with RFC 5987's filename*).

Why: a file name is built from a probe serial and a certificate number, and a serial is whatever
the probe or the operator said. A header must be latin-1, so a Chinese or Cyrillic serial made the
old `filename="..."` fail with a 500; and a `"` or `;` in it added parameters of its own. Here the
real name goes percent-encoded as UTF-8 in `filename*`, which every current browser prefers, and
`filename` carries an ASCII stand-in (anything outside a small safe set becomes `_`) for old ones.
"""

from __future__ import annotations

import re
from urllib.parse import quote

from rig.errors import InvalidInput

#: RFC 5987 attr-char: what may stand unencoded in filename*.
_ATTR_SAFE = "!#$&+-.^_`|~"
_FALLBACK_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")


def content_disposition(filename: str, disposition: str = "attachment") -> str:
    """`attachment; filename="ascii"; filename*=UTF-8''percent-encoded` for any ``filename``."""
    if disposition not in ("attachment", "inline"):
        raise InvalidInput(f"disposition {disposition!r} is not attachment or inline")
    name = "".join(ch if ch.isprintable() and ch not in "/\\" else "_" for ch in str(filename)) or "download"
    fallback = _FALLBACK_UNSAFE.sub("_", name)
    return f"{disposition}; filename=\"{fallback}\"; filename*=UTF-8''{quote(name, safe=_ATTR_SAFE)}"
