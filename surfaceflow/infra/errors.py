"""One-line input errors and the validators that raise them.

Every check raises :class:`InvalidParameter` (an :class:`InputError`, a ``ValueError``) whose one-line
message names the field, the value received and the allowed range. Fields are the library's names
(``width``, ``t_start``, ``np_ranks``); the command line translates them into its flags.

A value outside its range is worded by where it came from, in one place (:func:`out_of_range`): the user's
own input (``INPUT``: a flag or an argument, "mu_w=-1 is out of range: allowed [...]", the only wording the
command line turns into a flag), a field of the user's scene (``SCENE``), a value measured in the DEM or
mapped from its particles (``MEASURED``: a finding about the flow, not a mistake) or a value a step of the
library built (``INTERNAL``: the step is named). :meth:`InvalidParameter.of` words the same refusal for
another origin (docs/decisions/0024-measured-inputs-outside-the-range.md).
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


#: the origins of a value checked against a range (module docstring)
INPUT, SCENE, MEASURED, INTERNAL = "input", "scene", "measured", "internal"
ORIGINS = (INPUT, SCENE, MEASURED, INTERNAL)
#: how a message about a value the user did not type writes the theory's names
SYMBOLS = {"mu_w": "μ_w", "alpha": "α", "delta": "δ", "beta0": "β₀", "tan_theta": "tan θ"}


def out_of_range(name: str, value, allowed: str, why: str = "", origin: str = INPUT, source: str = "") -> str:
    """The one line saying that ``name`` = ``value`` lies outside ``allowed``, worded for its ``origin``.

    Parameters
    ----------
    name : str
        The library's name of the value (``mu_w``, ``W``).
    value
        The value received (a number, or a description such as ``"1 - e^2 = 1.2"``).
    allowed : str
        The allowed range, e.g. ``"[1e-06, 1e+06]"``.
    why : str
        What the refusal means, appended (in brackets for the user's input, after a colon otherwise).
    origin : str
        One of ``ORIGINS``.
    source : str
        For ``SCENE`` the scene key the value is (``sidewalls.friction``); for ``MEASURED`` how it was obtained
        (``measured``, ``mapped``; default ``measured``); for ``INTERNAL`` the step that built it.

    Returns
    -------
    str
        ``INPUT``: ``"mu_w=-1 is out of range: allowed [1e-06, 1e+06]"``, starting with ``name`` so that the
        command line can put its flag there; ``SCENE``: ``"the scene's sidewalls.friction = 1e-07 (the theory's
        μ_w) is outside the theory's range [...]"``; ``MEASURED``: ``"the measured μ_w = -0.000112 is outside the
        theory's range [...]: <why>"``; ``INTERNAL``: ``"internal step 'shallow start of the sweep': W = 0.00019
        is outside the theory's range [...]"``. Only the first names the field as the user's.

    Raises
    ------
    ValueError
        For an ``origin`` not in ``ORIGINS``.
    """
    if origin not in ORIGINS:
        raise ValueError(f"origin {origin!r}: one of {', '.join(ORIGINS)}")
    if origin == INPUT:
        text = f"{name}={value!r} is out of range: allowed {allowed}"
        return f"{text} ({why})" if why else text
    shown = f"{value:.3g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)
    symbol = SYMBOLS.get(name, name)
    head = {SCENE: f"the scene's {source} = {shown} (the theory's {symbol})",
            MEASURED: f"the {source or 'measured'} {symbol} = {shown}",
            INTERNAL: f"internal step '{source}': {symbol} = {shown}"}[origin]
    text = f"{head} is outside the theory's range {allowed}"
    return f"{text}: {why}" if why else text


class InvalidParameter(InputError):
    """A parameter outside its valid range; ``name`` is the parameter's name, ``origin`` where its value came
    from (one of ``ORIGINS``, default the user's ``INPUT``) and ``source`` what :func:`out_of_range` names
    for that origin. Only a refusal of the user's input carries ``field`` (the name), so only it is ever
    printed with a flag."""

    def __init__(self, name: str, value, allowed: str, why: str = "", origin: str = INPUT, source: str = ""):
        self.name = name
        self.value = value
        self.allowed = allowed
        self.why = why
        self.origin = origin
        self.source = source
        super().__init__(out_of_range(name, value, allowed, why, origin, source),
                         field=name if origin == INPUT else None)

    def of(self, origin: str, source: str = "", why: str | None = None) -> InvalidParameter:
        """The same refusal for a value of ``origin`` (``source`` and ``why`` as in :func:`out_of_range`;
        ``why`` None keeps this one's).

        Returns
        -------
        InvalidParameter
            A plain :class:`InvalidParameter` with this one's name, value and allowed range.
        """
        return InvalidParameter(self.name, self.value, self.allowed, self.why if why is None else why, origin, source)

    def in_step(self, step: str) -> InvalidParameter:
        """This refusal as that of a value the library's step ``step`` built (``INTERNAL``).

        One already worded for another origin than the user's input is returned as it is.

        Parameters
        ----------
        step : str

        Returns
        -------
        InvalidParameter
        """
        return self.of(INTERNAL, step) if self.origin == INPUT else self


def check_real(name: str, value, low: float | None = None, high: float | None = None,
               low_open: bool = True, high_open: bool = True) -> float:
    """Return ``value`` as a float if it is finite and inside the interval, else raise.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : object
    low, high : float or None, optional
        The bounds; ``None`` means unbounded.
    low_open, high_open : bool, optional
        Choose strict inequalities.

    Returns
    -------
    float

    Raises
    ------
    InvalidParameter
        For a value that is not a real number, not finite, or outside the interval.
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
    """Return ``value`` if it is an integer ≥ 1 (a bool is not), else raise.

    Parameters
    ----------
    name : str
    value : object

    Returns
    -------
    int

    Raises
    ------
    InvalidParameter
        Unless ``value`` is an integer ≥ 1.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidParameter(name, value, "an integer >= 1")
    return value
