"""The JSON rendering: sorted keys, two-space indent, UTF-8 (non-ASCII kept as is), newline at the end.

Pretty JSON is fine for a signed file: verify() re-serialises canonically, so whitespace and key
order in the file do not matter, only the values.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def to_json(certificate: dict) -> str:
    return json.dumps(certificate, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n"


def write_json(certificate: dict, path: str | os.PathLike) -> Path:
    target = Path(path)
    target.write_text(to_json(certificate), encoding="utf-8")
    return target

