"""The JSON rendering: sorted keys, two-space indent, UTF-8 (non-ASCII kept as is), newline at the end.

Pretty JSON is fine for a signed file: verify() re-serialises canonically, so whitespace and key
order in the file do not matter, only the values.
"""

from __future__ import annotations

import json


def to_json(certificate: dict) -> str:
    """The file's text (rig.runner.certificate_files.write_json writes it)."""
    return json.dumps(certificate, indent=2, sort_keys=True, ensure_ascii=False, allow_nan=False) + "\n"

