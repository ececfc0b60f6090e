"""Exceptions of tipguard.

Bad input is rejected before anything runs, with a message that names the field, the
bad value and the allowed range (``ValidationError``); a bad preset or scenario file
also names the file (``ConfigError``).
"""

from __future__ import annotations

from typing import Any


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
