"""Typed, versioned records: the hand-offs between stages (run.json, the profiles' metadata, report.json,
a campaign row) as frozen dataclasses that check themselves when they are read.

A record class subclasses :class:`Record` and is a ``@dataclass(frozen=True)``; it names its ``LAYOUT``
(a string written into the JSON) and its ``LAYOUT_VERSION``. ``to_json`` writes ``{"layout": ...,
"layout_version": ..., <fields>}``; ``from_json`` / ``from_dict`` refuse, with one :class:`InputError`
line naming the source and the field, a document of another layout, of a newer version, with a missing
or unknown field, or with a value of the wrong type. Nested records, ``dict[str, Record]`` and
``list[Record]`` are read recursively, so a reader fails at load, never deep inside a figure.

Field types understood: ``str``, ``int``, ``float`` (an int is accepted), ``bool``, ``dict``, ``list``,
``Any``, ``X | None``, ``list[X]``, ``dict[str, X]``, ``tuple[X, ...]`` and nested records.
"""
from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from pathlib import Path
from typing import Any, ClassVar

from .errors import InputError
from .files import write_text_atomic


class Record:
    """Base of the typed hand-off records (see the module docstring)."""

    LAYOUT: ClassVar[str] = ""
    LAYOUT_VERSION: ClassVar[int] = 1

    def to_dict(self) -> dict:
        """The record as plain JSON types, with ``layout`` and ``layout_version`` first.

        Returns
        -------
        dict
        """
        return {"layout": self.LAYOUT, "layout_version": self.LAYOUT_VERSION, **plain_json(self)}

    def to_json(self, indent: int | None = 1) -> str:
        """The record as JSON text (non-finite floats as null).

        Parameters
        ----------
        indent : int or None, optional

        Returns
        -------
        str
        """
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data, source: str = "record"):
        """The record of a parsed JSON object.

        Parameters
        ----------
        data : object
        source : str, optional
            Where it is from, for messages.

        Returns
        -------
        Record

        Raises
        ------
        InputError
            For data that is not an object, another layout, a layout version this surfaceflow does not read, or fields
            that do not fit.
        """
        if not isinstance(data, dict):
            raise InputError(f"{source}: expected a JSON object of layout {cls.LAYOUT!r}, got {type(data).__name__}")
        layout, version = data.get("layout"), data.get("layout_version")
        if layout != cls.LAYOUT:
            raise InputError(f"{source}: layout {layout!r}, expected {cls.LAYOUT!r}")
        if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= cls.LAYOUT_VERSION:
            raise InputError(f"{source}: layout_version {version!r} of {cls.LAYOUT!r}; this surfaceflow reads "
                             f"1..{cls.LAYOUT_VERSION} (a newer surfaceflow wrote it?)")
        body = {k: v for k, v in data.items() if k not in ("layout", "layout_version")}
        return _build(cls, body, source)

    @classmethod
    def from_json(cls, text: str, source: str = "record"):
        """The record of JSON text.

        Parameters
        ----------
        text : str
        source : str, optional
            Where it is from, for messages.

        Returns
        -------
        Record

        Raises
        ------
        InputError
            For text that is not JSON, or as :meth:`from_dict`.
        """
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise InputError(f"{source}: not JSON ({exc})") from None
        return cls.from_dict(data, source)

    @classmethod
    def read(cls, path):
        """Read a record from a JSON file.

        Parameters
        ----------
        path : str or path-like

        Returns
        -------
        Record

        Raises
        ------
        InputError
            One line, for a missing or malformed file.
        """
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
        return cls.from_json(text, str(path))

    def write(self, path) -> None:
        """Write the record to ``path`` atomically (temporary file + rename).

        Parameters
        ----------
        path : str or path-like
        """
        write_text_atomic(path, self.to_json() + "\n")

    def replace(self, **changes):
        """A copy of the record with ``changes`` (``dataclasses.replace``).

        Parameters
        ----------
        **changes
            Field name → new value.

        Returns
        -------
        Record
        """
        return dataclasses.replace(self, **changes)


def plain_json(x):
    """``x`` as plain JSON types; non-finite floats become None.

    Parameters
    ----------
    x : object
        Records, dicts, lists, numpy arrays and scalars.

    Returns
    -------
    object
    """
    if isinstance(x, Record):
        return {f.name: plain_json(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): plain_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain_json(v) for v in x]
    if hasattr(x, "tolist"):  # numpy arrays and scalars
        return plain_json(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _build(cls, body: dict, source: str):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(body) - set(fields))
    if unknown:
        raise InputError(f"{source}: unknown field {unknown[0]!r} in {cls.LAYOUT or cls.__name__}")
    hints = _hints(cls)
    values = {}
    for name, field in fields.items():
        if name not in body:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise InputError(f"{source}: missing field {name!r} in {cls.LAYOUT or cls.__name__}")
            continue
        values[name] = _convert(body[name], hints[name], f"{source}: {name}")
    return cls(**values)


def _convert(value, annotation, where: str):
    origin = typing.get_origin(annotation)
    if annotation is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(annotation)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(value, option, where)
            except InputError as exc:
                errors.append(str(exc))
        raise InputError(errors[0] if len(errors) == 1 else f"{where}: {value!r} is none of {annotation}")
    if isinstance(annotation, type) and issubclass(annotation, Record):
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected an object, got {type(value).__name__}")
        return _build(annotation, value, where)
    if origin is list or origin is tuple:
        if not isinstance(value, list):
            raise InputError(f"{where}: expected a list, got {type(value).__name__}")
        (item,) = typing.get_args(annotation)[:1]
        items = [_convert(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return items if origin is list else tuple(items)
    if origin is dict:
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected an object, got {type(value).__name__}")
        _, item = typing.get_args(annotation)
        return {k: _convert(v, item, f"{where}.{k}") for k, v in value.items()}
    if annotation is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif annotation in (str, bool, dict, list):
        if isinstance(value, annotation):
            return value
    else:
        raise TypeError(f"record field type {annotation!r} is not supported")
    raise InputError(f"{where}: expected {annotation.__name__}, got {type(value).__name__} {value!r}"[:200])
