"""JSON columns: written compact and strict (no NaN), read back as Python (sqlite-utils returns str)."""

from __future__ import annotations

import json
import math
from typing import Any


def plain(value: Any) -> Any:
    """numpy scalars/arrays and tuples into JSON-ready Python; NaN/inf refused with a clear error."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return plain(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError("a value is NaN or infinite; store null (None) for a missing number instead")
        return float(value)
    if hasattr(value, "item"):
        return plain(value.item())
    raise TypeError(f"cannot store a {type(value).__name__} as JSON; convert it to numbers, text, lists or dicts")


def dumps(value: Any) -> str:
    return json.dumps(plain(value), ensure_ascii=False, separators=(",", ":"), allow_nan=False)


def loads(text: str | None, default: Any = None) -> Any:
    if text is None:
        return default
    return json.loads(text)
