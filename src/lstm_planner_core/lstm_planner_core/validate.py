"""The checks every config dataclass makes of its fields, written once.

Each check raises the caller's own error class (``error``), so a config keeps reporting its
own type (``PlannerConfigError``, ``RecallError``, ...), with one wording everywhere:
``"NAME must be an integer >= 1, got VALUE"``, ``"NAME must be finite and > 0, got VALUE"``.
Booleans are never numbers here (``True`` is not a count of threads).
"""

from __future__ import annotations

import math
import numbers


def require_int(value: object, name: str, error: type[Exception], minimum: int = 1) -> None:
    """``value`` is an integer (not a bool) and at least ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise error(f"{name} must be an integer >= {minimum}, got {value!r}")


def require_finite(value: object, name: str, error: type[Exception],
                   above: float | None = None, at_least: float | None = None) -> None:
    """``value`` is a finite real number (not a bool), ``> above`` and ``>= at_least`` where
    given."""
    bound = "" if above is None else f" and > {above:g}"
    bound += "" if at_least is None else f" and >= {at_least:g}"
    message = f"{name} must be finite{bound}, got {value!r}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(message)
    number = float(value)
    if not math.isfinite(number) or (above is not None and not number > above) \
            or (at_least is not None and not number >= at_least):
        raise error(message)
