"""TOML literals of preset values (the writer side of ``tomllib``)."""

from __future__ import annotations

import math
from typing import Any

from tipguard.errors import ValidationError


def toml_value(v: Any) -> str:
    """A TOML literal of a preset value (bool, int, float, string, list)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise ValidationError("preset override", v, "a number, bool, string or list")
