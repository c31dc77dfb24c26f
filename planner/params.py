"""Reading the planner's parameter dataclasses from plain mappings (parsed JSON or TOML).

Every settings class of the planner (:class:`~planner.timing.timer.TimingParams`,
:class:`~planner.timing.transfer.TransferParams`, :class:`~planner.sequencing.sequencer.GAParams`,
:class:`~planner.kinematics.ik.IKParams`) is a frozen dataclass that validates itself in
``__post_init__``; its ``from_dict`` is a thin wrapper of :func:`params_from_dict`, so that they all
read a mapping the same way:

* an unknown key is an error naming the key, where it is, the allowed names and the closest
  allowed name (``difflib``);
* a field whose type is itself a dataclass (``TransferParams.timing``) takes a nested mapping,
  read by the same rules, or an instance of that class; anything else is an error;
* a validation error of any level becomes the caller's error class, its ``field`` the full
  dotted path (``"timing.n_intervals"``, or ``"options.transfer.timing.n_intervals"`` with
  ``prefix="options.transfer"``) and its ``value`` the offending value.

:func:`params_as_dict` is the inverse: ``params_from_dict(cls, params_as_dict(p)) == p``.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import typing
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from planner.exceptions import PlannerError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["params_as_dict", "params_from_dict", "unknown_key_error"]

P = TypeVar("P", bound="DataclassInstance")


def params_from_dict(
    cls: type[P],
    data: Any,
    *,
    error: type[PlannerError] = PlannerError,
    prefix: str = "",
) -> P:
    """Build the parameter dataclass ``cls`` from a plain mapping of its field names.

    Parameters
    ----------
    cls
        A dataclass whose ``__post_init__`` validates it (raising a :class:`PlannerError`).
    data
        Mapping of field names to values; omitted fields keep their defaults. A field whose
        type is a dataclass takes a nested mapping (read recursively) or an instance.
    error
        Class of every error raised, whatever level it comes from (e.g.
        :class:`~planner.exceptions.TransferError` for
        :class:`~planner.timing.transfer.TransferParams`,
        :class:`~planner.exceptions.TaskError` for a task document). An error of the
        constructor that is already of this class and needs no path keeps its identity.
    prefix
        Dotted path of ``data`` in the caller's document (``"options.transfer"``), put in front
        of every field name the errors report; ``""`` for none.

    Returns
    -------
    P
        The validated instance.

    Raises
    ------
    PlannerError
        Of class ``error``: ``data`` (or a nested value) is not a mapping, a key is unknown, or
        a value is invalid. ``field`` is the full dotted path of the offending entry and
        ``value`` the offending value (the key itself for an unknown key).
    """
    if not isinstance(data, Mapping):
        if prefix:
            what = f"{prefix} must be a mapping of {cls.__name__} options"
        else:
            what = f"{cls.__name__} options must be a mapping"
        raise error(f"{what}, got {type(data).__name__}", field=prefix or None, value=data)
    names = _field_names(cls)
    unknown = sorted((k for k in data if k not in names), key=str)
    if unknown:
        raise unknown_key_error(f"{cls.__name__} option", unknown, names, error, prefix)
    nested = _nested_fields(cls)
    kw: dict[str, Any] = {}
    for key, value in data.items():
        sub = nested.get(key)
        if sub is not None and not isinstance(value, sub):  # a mapping, or else an error
            value = params_from_dict(sub, value, error=error, prefix=_join(prefix, key))
        kw[key] = value
    try:
        return cls(**kw)
    except PlannerError as exc:
        relocated = _relocated(exc, error, prefix)
        if relocated is exc:
            raise
        raise relocated from exc


def params_as_dict(params: DataclassInstance) -> dict[str, Any]:
    """The fields of a parameter dataclass as a plain dict, nested ones as nested dicts.

    Parameters
    ----------
    params
        An instance of a parameter dataclass.

    Returns
    -------
    dict
        JSON-ready for the planner's parameter classes; round-trips through
        :func:`params_from_dict`.
    """
    return dataclasses.asdict(params)


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


@functools.cache
def _field_names(cls: type[DataclassInstance]) -> tuple[str, ...]:
    """The names a mapping may give: the ``__init__`` fields, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


@functools.cache
def _nested_fields(cls: type[DataclassInstance]) -> dict[str, type[DataclassInstance]]:
    """The fields whose declared type is a dataclass, with that type."""
    hints = typing.get_type_hints(cls)
    out: dict[str, type[DataclassInstance]] = {}
    for name in _field_names(cls):
        hint = hints.get(name)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            out[name] = hint
    return out


def unknown_key_error(
    what: str,
    unknown: list[Any],
    names: tuple[str, ...] | list[str] | set[str],
    error: type[PlannerError] = PlannerError,
    prefix: str = "",
) -> PlannerError:
    """The error for unknown keys of a mapping: the first (sorted) named with its path, the
    closest allowed name (``difflib``), every allowed name, and the other unknown keys.

    The one wording of an unknown key everywhere: the parameter classes, the task document's
    own fields (:mod:`planner.task`) and the service's request schemas use it.

    Parameters
    ----------
    what
        What the keys are, e.g. ``"TransferParams option"`` or ``"field"``.
    unknown
        The unknown keys (at least one).
    names
        The allowed names.
    error
        Class of the error returned.
    prefix
        Dotted path of the mapping in the caller's document (``""`` for the top level).

    Returns
    -------
    PlannerError
        Of class ``error``, ``field`` the first unknown key's full path, ``value`` that key.
    """
    unknown = sorted(unknown, key=str)
    key = unknown[0]
    where = f" in {prefix}" if prefix else ""
    close = difflib.get_close_matches(str(key), [str(n) for n in names], n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    others = f"; also unknown: {', '.join(map(repr, unknown[1:]))}" if unknown[1:] else ""
    return error(
        f"unknown {what} {key!r}{where}{hint}; "
        f"allowed: {', '.join(sorted(map(str, names)))}{others}",
        field=_join(prefix, str(key)),
        value=key,
    )


def _relocated(exc: PlannerError, error: type[PlannerError], prefix: str) -> PlannerError:
    """``exc`` as an ``error`` whose field is its full path under ``prefix``.

    ``exc`` itself when it already is one and the path is unchanged. A message that starts with
    the field's name gets the full path there instead (``timing.n_intervals must be ...``); any
    other message is prefixed with the path.
    """
    path = _join(prefix, exc.field) if exc.field else (prefix or None)
    if isinstance(exc, error) and path == exc.field:
        return exc
    message = exc.message
    if path is not None and path != exc.field:
        if exc.field and message.startswith(f"{exc.field} "):
            message = path + message[len(exc.field) :]
        else:
            message = f"{path}: {message}"
    return error(message, field=path, value=exc.value)
