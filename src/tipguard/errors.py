"""Exceptions of tipguard.

Bad input is rejected before anything runs, with a message that names the field, the
bad value and the allowed range (``ValidationError``); a bad preset or scenario file
also names the file (``ConfigError``).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np


class TipguardError(Exception):
    """Base class of every error tipguard raises on purpose."""


class ValidationError(TipguardError, ValueError):
    """An input value outside its allowed range.

    Attributes:
        field: Name of the offending field, e.g. ``"Machine.m_bc"``.
        value: The value that was given.
        allowed: Human-readable allowed range, e.g. ``"> 0 kg"``.
    """

    def __init__(self, field: str, value: Any, allowed: str, detail: str = "") -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        msg = f"{field} = {value!r} is invalid: expected {allowed}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class ConfigError(ValidationError):
    """A preset or scenario file with an unknown key or a bad value.

    The message names the file, the field, the value and what was expected.
    """

    def __init__(self, path: Any, field: str, value: Any, allowed: str, detail: str = "") -> None:
        self.path = path
        super().__init__(f"{path}: {field}", value, allowed, detail)


#: the largest finite float: ``check_real(field, v, -FINITE_MAX, FINITE_MAX, ...)`` accepts
#: every finite number and nothing else
FINITE_MAX = sys.float_info.max
#: the smallest positive float: ``check_real(field, v, POSITIVE_MIN, ...)`` means v > 0
POSITIVE_MIN = math.ulp(0.0)


def check_real(field: str, value: Any, lo: float, hi: float, allowed: str) -> float:
    """``value`` as a float if it is a real number (not a bool) in [lo, hi] — finite, or
    +inf when ``hi`` is +inf; else ``ValidationError(field, value, allowed)``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValidationError(field, value, allowed, "not a real number")
    x = float(value)
    if not ((math.isfinite(x) or (x == math.inf and hi == math.inf)) and lo <= x <= hi):
        raise ValidationError(field, value, allowed)
    return x


def check_vector(field: str, value: Any, n: int, lo: float, hi: float,
                 allowed: str) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` floats, each finite and in [lo, hi]; else
    ``ValidationError(field, value, allowed)``."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValidationError(field, value, allowed, "not numeric") from exc
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < lo) or np.any(arr > hi):
        raise ValidationError(field, value, allowed)
    return tuple(float(v) for v in arr)


# --------------------------------------------------------------------------- validation
def check_tuple(name: str, value: Any, n: int) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats (a single number is repeated ``n`` times); else
    ``ValidationError(name, value, ...)``."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, value, f"{n} numbers") from exc
    if arr.size == 1 and n > 1:
        arr = np.full(n, float(arr[0]))
    if arr.size != n:
        raise ValidationError(name, value, f"{n} numbers")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(name, value, "finite numbers")
    return tuple(float(x) for x in arr)


def check_range(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                *, lo_open: bool = False, unit: str = "") -> None:
    """Raise ``ValidationError`` unless every entry of ``value`` lies in the range."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    bad = ~np.isfinite(arr)
    if lo is not None:
        bad |= (arr <= lo) if lo_open else (arr < lo)
    if hi is not None:
        bad |= arr > hi
    if np.any(bad):
        lo_s = "" if lo is None else (f"> {lo:g}" if lo_open else f">= {lo:g}")
        hi_s = "" if hi is None else f"<= {hi:g}"
        allowed = " and ".join(s for s in (lo_s, hi_s) if s) or "finite"
        raise ValidationError(name, value, f"{allowed} {unit}".strip())
