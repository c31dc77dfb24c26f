"""Frozen dataclasses as JSON documents: one (de)serialization driven by the type hints.

A result class subclasses :class:`Document`; its fields' type hints say what the JSON holds::

    str, int, float, bool, None          as is (an int is accepted for a float)
    X | None                             X or null
    tuple[X, ...]                        a JSON array of X
    dict[str, X]                         a JSON object of X
    a Document subclass                  a nested object, field by field
    a dataclass with as_dict/from_dict   delegated to those (e.g. :class:`planner.PlanOptions`)
    any other dataclass                  a nested object, field by field

A field's JSON key is its name unless its metadata gives another (:func:`json_key`: ``"from"`` is
no Python name); a field with :data:`OMIT_NONE` metadata is left out while it is ``None`` (and
read as ``None`` when absent, with or without a default).
:meth:`Document.from_dict` checks every value against its hint and raises
:class:`~planner.exceptions.PlannerError` naming the field path (``legs[3].usage.t_s[7]``).
:func:`document_fields` lets other code (the service's response schemas) walk the same fields,
so the documented shape cannot drift from the written one.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self, TypeVar

from planner.exceptions import PlannerError

__all__ = ["OMIT_NONE", "Document", "DocumentField", "document_fields", "json_key"]

T = TypeVar("T")

_KEY = "cycletime.key"
_OMIT = "cycletime.omit_none"


def json_key(key: str) -> dict[str, Any]:
    """Field metadata giving a field the JSON key ``key``: ``field(metadata=json_key("from"))``."""
    return {_KEY: key}


OMIT_NONE: dict[str, Any] = {_OMIT: True}
"""Field metadata leaving a field out of the document while it is ``None``:
``field(default=None, metadata=OMIT_NONE)``."""


@dataclass(frozen=True, slots=True)
class DocumentField:
    """One field of a document class: its Python name, JSON key, resolved hint, omission."""

    name: str
    key: str
    hint: Any
    omit_none: bool
    required: bool


def document_fields(cls: type) -> tuple[DocumentField, ...]:
    """The fields of a dataclass as its document writes them, in order."""
    cached = _FIELDS.get(cls)
    if cached is not None:
        return cached
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name.startswith("_"):
            continue
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        out.append(
            DocumentField(
                f.name, f.metadata.get(_KEY, f.name), hints[f.name], bool(f.metadata.get(_OMIT)),
                required,
            )
        )  # fmt: skip
    _FIELDS[cls] = tuple(out)
    return _FIELDS[cls]


_FIELDS: dict[type, tuple[DocumentField, ...]] = {}


class Document:
    """Mixin of the frozen result dataclasses: :meth:`as_dict` and :meth:`from_dict`."""

    __slots__ = ()

    def as_dict(self) -> dict[str, Any]:
        """The JSON document (plain lists, dicts, numbers, strings, booleans and ``None``)."""
        return _dump_fields(self)

    @classmethod
    def from_dict(cls, data: Any, *, path: str = "") -> Self:
        """Read a document written by :meth:`as_dict`.

        Raises
        ------
        PlannerError
            A missing, unknown or mistyped value; ``field`` is its path, e.g. ``legs[3].to``.
        """
        return _load_fields(cls, data, path)


# --------------------------------------------------------------------------------------------
# Writing


def _dump(value: Any) -> Any:
    if value is None or isinstance(value, str | bool | int | float):
        return value
    if isinstance(value, tuple | list):
        return [_dump(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _dump(v) for k, v in value.items()}
    if isinstance(value, Document):
        return _dump_fields(value)
    if dataclasses.is_dataclass(value):
        as_dict = getattr(value, "as_dict", None)
        return as_dict() if callable(as_dict) else _dump_fields(value)
    if hasattr(value, "tolist"):  # a numpy scalar or array
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} into a document")


def _dump_fields(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in document_fields(type(obj)):
        value = getattr(obj, f.name)
        if value is None and f.omit_none:
            continue
        out[f.key] = _dump(value)
    return out


# --------------------------------------------------------------------------------------------
# Reading


def _fail(path: str, expected: str, value: Any) -> PlannerError:
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    return PlannerError(
        f"{path or 'document'} must be {expected}, got {shown}",
        field=path or None,
        value=value if isinstance(value, str | int | float | bool) or value is None else shown,
    )


def _load(hint: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return _load(rest[0], value, path)
        for a in rest:  # a union of plain types: the first that takes the value
            try:
                return _load(a, value, path)
            except PlannerError:
                continue
        raise _fail(path, " or ".join(getattr(a, "__name__", str(a)) for a in rest), value)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise _fail(path, "a list", value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_load(args[0], v, f"{path}[{k}]") for k, v in enumerate(value))
        if len(args) != len(value):
            raise _fail(path, f"a list of {len(args)} values", value)
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_load(a, v, f"{path}[{k}]") for k, (a, v) in pairs)
    if origin in (dict, Mapping) or hint in (dict, Mapping):
        args = typing.get_args(hint)
        if not isinstance(value, Mapping):
            raise _fail(path, "an object", value)
        item = args[1] if len(args) == 2 else Any
        return {str(k): _load(item, v, f"{path}.{k}") for k, v in value.items()}
    if hint is Any:
        return value
    if hint is float:
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not number or not math.isfinite(value):
            raise _fail(path, "a finite number", value)
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(path, "an integer", value)
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise _fail(path, "true or false", value)
        return value
    if hint is str:
        if not isinstance(value, str):
            raise _fail(path, "a string", value)
        return value
    if hint is type(None):
        if value is not None:
            raise _fail(path, "null", value)
        return None
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if issubclass(hint, Document):
            return hint.from_dict(value, path=path)
        from_dict = getattr(hint, "from_dict", None)
        if callable(from_dict):
            if not isinstance(value, Mapping):
                raise _fail(path, "an object", value)
            return from_dict(value)
        return _load_fields(hint, value, path)
    raise TypeError(f"{path}: no reader for type {hint!r}")


def _load_fields(cls: type[T], data: Any, path: str) -> T:
    if not isinstance(data, Mapping):
        raise _fail(path, "an object", data)
    fields = document_fields(cls)
    keys = {f.key for f in fields}
    extra = sorted(str(k) for k in data if k not in keys)
    where = f"{path}." if path else ""
    if extra:
        raise PlannerError(
            f"{where}{extra[0]} is not a field of {cls.__name__}; "
            f"its fields are {', '.join(sorted(keys))}",
            field=f"{where}{extra[0]}",
            value=extra[0],
        )
    kwargs: dict[str, Any] = {}
    for f in fields:
        if f.key not in data:
            if f.omit_none:  # left out of the document because it is None
                kwargs[f.name] = None
            elif f.required:
                raise PlannerError(f"{where}{f.key} is missing", field=f"{where}{f.key}")
            continue
        kwargs[f.name] = _load(f.hint, data[f.key], f"{where}{f.key}")
    try:
        return cls(**kwargs)
    except PlannerError:
        raise
    except (TypeError, ValueError) as exc:
        raise PlannerError(f"{path or cls.__name__}: {exc}", field=path or None) from exc
