"""Validation helpers shared by every config dataclass.

Every config is a frozen dataclass whose ``__post_init__`` calls these helpers; a bad value raises
:class:`ConfigError` naming the class, the field and the reason.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence


class ConfigError(ValueError):
    """A config field holds an impossible value. The message names ``Class.field`` and why."""

    def __init__(self, owner: object, field: str, reason: str) -> None:
        cls = owner if isinstance(owner, str) else type(owner).__name__
        self.owner = cls
        self.field = field
        self.reason = reason
        super().__init__(f"{cls}.{field}: {reason}")


def reject_unknown(cls: type, keys: Iterable[str]) -> None:
    """Raise :class:`ConfigError` naming the first of ``keys`` that is not a field of dataclass ``cls``."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(keys) - known)
    if unknown:
        raise ConfigError(cls.__name__, unknown[0], f"unknown field (known: {sorted(known)})")


def _value(obj: object, field: str) -> object:
    return getattr(obj, field)


def finite(obj: object, *fields: str) -> None:
    """Each named field (a number or a sequence of numbers) must be finite."""
    for f in fields:
        v = _value(obj, f)
        vals = v if isinstance(v, Sequence) else (v,)
        for x in vals:
            if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(float(x)):
                raise ConfigError(obj, f, f"must be a finite number, got {v!r}")


def positive(obj: object, *fields: str) -> None:
    """Each named numeric field must be finite and > 0."""
    finite(obj, *fields)
    for f in fields:
        v = _value(obj, f)
        vals = v if isinstance(v, Sequence) else (v,)
        if any(float(x) <= 0.0 for x in vals):
            raise ConfigError(obj, f, f"must be > 0, got {v!r}")


def non_negative(obj: object, *fields: str) -> None:
    """Each named numeric field must be finite and >= 0."""
    finite(obj, *fields)
    for f in fields:
        v = _value(obj, f)
        vals = v if isinstance(v, Sequence) else (v,)
        if any(float(x) < 0.0 for x in vals):
            raise ConfigError(obj, f, f"must be >= 0, got {v!r}")


def in_range(obj: object, field: str, lo: float, hi: float) -> None:
    """The named numeric field must lie in the closed interval [lo, hi]."""
    finite(obj, field)
    v = float(_value(obj, field))
    if not lo <= v <= hi:
        raise ConfigError(obj, field, f"must be in [{lo}, {hi}], got {v!r}")


def positive_int(obj: object, *fields: str) -> None:
    """Each named field must be an int >= 1."""
    for f in fields:
        v = _value(obj, f)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ConfigError(obj, f, f"must be an integer >= 1, got {v!r}")


def non_negative_int(obj: object, *fields: str) -> None:
    """Each named field must be an int >= 0."""
    for f in fields:
        v = _value(obj, f)
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ConfigError(obj, f, f"must be an integer >= 0, got {v!r}")


def one_of(obj: object, field: str, choices: Sequence[str]) -> None:
    """The named field must be one of ``choices``."""
    v = _value(obj, field)
    if v not in choices:
        raise ConfigError(obj, field, f"must be one of {sorted(choices)}, got {v!r}")


def divides(obj: object, field: str, rate_hz: float, base_hz: float, base_name: str) -> None:
    """``base_hz`` must be an integer multiple of ``rate_hz`` (both Hz)."""
    ratio = base_hz / rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(
            obj, field, f"{rate_hz} Hz does not divide {base_name} = {base_hz} Hz (ratio {ratio:.6g})"
        )
