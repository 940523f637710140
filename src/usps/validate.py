"""The package's error and its validators: a leaf module (standard library only), so that every layer can refuse bad
input by field name without importing any other part of usps.

Each validator returns the checked, normalised value or raises :class:`UspsError` naming the field and its rule.
"""

from __future__ import annotations

import difflib
import math
import numbers
import warnings
from collections.abc import Callable, Iterable
from typing import Any


class UspsError(ValueError):
    """Invalid input: names the field and the rule it breaks."""

    def __init__(self, field_name: str, rule: str) -> None:
        self.field = field_name
        self.rule = rule
        super().__init__(f"{field_name} {rule}")


class UspsWarning(UserWarning):
    """A setting that can have no effect where it is given: it is kept, and said once, by field name."""


def warn(field_name: str, rule: str) -> None:
    """Warn (UspsWarning) that a field has no effect, in the words of an UspsError: `field rule`."""
    warnings.warn(UspsWarning(f"{field_name} {rule}"), stacklevel=3)


def short(value: object, limit: int = 40) -> str:
    """repr(value), cut to a length an error line can hold."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def suggest(name: object, choices: Iterable[object]) -> str:
    """' (did you mean X?)' for the nearest of choices to a misspelled name, or ''."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def finite(name: str, value: object) -> float:
    """A real number in the range of a double; a string such as "123" is not silently read as a number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise UspsError(name, f"must be a number, got {short(value)}")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError):
        raise UspsError(name, f"must be a number in the range of a double, got {short(value)}") from None
    if not math.isfinite(out):
        raise UspsError(name, "must be finite")
    return out


def positive(name: str, value: object) -> float:
    out = finite(name, value)
    if not out > 0:
        raise UspsError(name, "must be > 0")
    return out


def triple(name: str, value: object, check: Callable[[str, object], float]) -> tuple[float, float, float]:
    """A number (the same on each axis) or 3 numbers (x, y, z), each checked as name[i]."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = (value, value, value)
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") or not hasattr(value, "__iter__"):
        raise UspsError(name, f"must be a number or 3 numbers (x, y, z), got {short(value)}")
    if len(value) != 3:
        raise UspsError(name, f"must have 3 entries (x, y, z), got {len(value)}")
    x, y, z = (check(f"{name}[{i}]", v) for i, v in enumerate(value))
    return x, y, z


def whole(name: str, value: object, low: int, high: int) -> int:
    """An integer in [low, high] (booleans and floats refused: a seed is not rounded through a float)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= int(value) <= high:
        raise UspsError(name, f"must be a whole number in [{low}, {high}], got {short(value)}")
    return int(value)


def seed(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 <= int(value) < 2**64:
        raise UspsError(name, f"must be a whole number in [0, 2^64), got {short(value)}")
    return int(value)


def switch(name: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise UspsError(name, f"must be true or false, got {short(value)}")
    return value


def choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise UspsError(name, f"must be one of {', '.join(choices)}, got {short(value)}{suggest(value, choices)}")
    return value


def require(name: str, value: Any, cls: type | tuple[type, ...]) -> Any:
    if not isinstance(value, cls):
        names = " or ".join(c.__name__ for c in (cls if isinstance(cls, tuple) else (cls,)))
        raise UspsError(name, f"must be a {names}, got {short(value)}")
    return value
