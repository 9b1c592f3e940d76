"""JSON columns: written compact and strict (no NaN), read back as Python (sqlite-utils returns str)."""

from __future__ import annotations

import json
import math
from typing import Any

from rig.errors import InvalidInput


def plain(value: Any, non_finite: str = "refuse") -> Any:
    """numpy scalars/arrays and tuples into JSON-ready Python.

    NaN and infinities (JSON has none) are refused with a clear error, or become null when
    non_finite="null" (a certificate says "no value" rather than failing to issue).
    """
    kind = type(value)  # exact types first: a certificate body is ~20,000 plain floats, lists and dicts
    if kind is float:
        return value if math.isfinite(value) else _non_finite(non_finite)
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is list and all(type(v) is float for v in value) and all(map(math.isfinite, value)):
        return list(value)
    if isinstance(value, dict):
        return {str(k): plain(v, non_finite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, non_finite) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return plain(value.tolist(), non_finite)
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else _non_finite(non_finite)
    if hasattr(value, "item"):
        return plain(value.item(), non_finite)
    raise TypeError(f"cannot store a {type(value).__name__} as JSON; convert it to numbers, text, lists or dicts")


def _non_finite(non_finite: str) -> None:
    if non_finite == "null":
        return None
    raise InvalidInput("a value is NaN or infinite; store null (None) for a missing number instead")


def dumps(value: Any) -> str:
    return json.dumps(plain(value), ensure_ascii=False, separators=(",", ":"), allow_nan=False)


def loads(text: str | None, default: Any = None) -> Any:
    if text is None:
        return default
    return json.loads(text)
