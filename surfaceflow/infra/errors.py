"""One-line input errors and the validators that raise them.

Every check raises :class:`InvalidParameter` (an :class:`InputError`, a ``ValueError``) whose one-line
message names the field, the value received and the allowed range. Fields are the library's names
(``width``, ``t_start``, ``np_ranks``); the command line translates them into its flags.
"""
from __future__ import annotations

import math


class InputError(ValueError):
    """Bad user input. Its message is one line naming what is wrong and what is allowed; the CLI
    prints it as ``surfaceflow: error: <message>`` and exits with status 2.

    ``field`` (optional) is the library name of the input at fault; a message about a field starts
    with it, so a front end can replace it with its own spelling of that input (a flag)."""

    def __init__(self, message: str, field: str | None = None):
        self.field = field
        super().__init__(message)


class InvalidParameter(InputError):
    """A parameter outside its valid range; ``name`` is the parameter's name."""

    def __init__(self, name: str, value, allowed: str, why: str = ""):
        self.name = name
        self.value = value
        self.allowed = allowed
        text = f"{name}={value!r} is out of range: allowed {allowed}"
        super().__init__(f"{text} ({why})" if why else text, field=name)


def check_real(name: str, value, low: float | None = None, high: float | None = None,
               low_open: bool = True, high_open: bool = True) -> float:
    """Return ``value`` as a float if it is finite and inside the interval, else raise.

    ``low``/``high`` of ``None`` mean unbounded; ``*_open`` choose strict inequalities.
    """
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    allowed = f"{left}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{right}"
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(name, value, f"a real number in {allowed}") from None
    if not math.isfinite(x):
        raise InvalidParameter(name, value, f"a finite number in {allowed}")
    if low is not None and (x <= low if low_open else x < low):
        raise InvalidParameter(name, x, allowed)
    if high is not None and (x >= high if high_open else x > high):
        raise InvalidParameter(name, x, allowed)
    return x


def check_positive_int(name: str, value) -> int:
    """Return ``value`` if it is an integer ≥ 1 (a bool is not), else raise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidParameter(name, value, "an integer >= 1")
    return value
