"""Strict, typed loading of frozen dataclasses from JSON / YAML-like data.

:func:`load_dataclass` builds a dataclass from nested mappings, lists and
scalars, and refuses anything its annotations do not allow. Every refusal is
a ``ValueError`` that names the location, what was expected and what was
given, e.g.::

    tasks file stocs_tasks.yaml, task 'plane_koala', field 'time_limit': unknown field;
    allowed fields are name, table, ...

Annotations understood (nested freely):

- ``bool``, ``int``, ``float``, ``str``, ``None``, ``Any``: an ``int`` is
  accepted for a ``float`` (and converted), a ``bool`` is never a number,
  floats must be finite;
- ``Literal[...]``: one of the values, of the same type;
- ``X | Y`` (``X | None`` included): the alternative that takes the given
  kind of value (mapping, list, string, number, boolean, null);
- ``tuple[X, ...]`` and fixed-length ``tuple[X, Y, Z]``, from a list or tuple;
- ``Mapping[str, X]`` / ``dict[str, X]``: a mapping with string keys, loaded
  into a ``dict``;
- dataclasses: a mapping with one key per ``init`` field; fields with a
  default may be left out;
- ``Annotated[X, Bounds(...)]`` / ``Annotated[X, Length(...)]``: value bounds.

Rules between fields belong in the dataclass's ``__post_init__``: raising
:class:`FieldError` there gives the same message, with the location added.

A bottom-layer utility: it imports nothing from ``contactbench``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
from collections.abc import Mapping
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

__all__ = ["Bounds", "FieldError", "Length", "describe", "load_dataclass", "load_value"]

T = TypeVar("T")

_MAX_SHOWN = 160


@dataclasses.dataclass(frozen=True)
class Bounds:
    """``Annotated`` metadata: bounds on a number (``ge``: >=, ``gt``: >, ``le``: <=, ``lt``: <)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    def holds(self, v: float) -> bool:
        return ((self.ge is None or v >= self.ge) and (self.gt is None or v > self.gt)
                and (self.le is None or v <= self.le) and (self.lt is None or v < self.lt))

    def describe(self) -> str:
        parts = [f"{op} {format(b, 'g')}" for op, b in
                 ((">=", self.ge), (">", self.gt), ("<=", self.le), ("<", self.lt))
                 if b is not None]
        return " and ".join(parts)


@dataclasses.dataclass(frozen=True)
class Length:
    """``Annotated`` metadata: bounds on the length of a tuple, mapping or string.

    A string's surrounding whitespace does not count, so ``Length(min=1)``
    means a string with some text.
    """

    min: int | None = None
    max: int | None = None

    def holds(self, v: Any) -> bool:
        n = len(v.strip()) if isinstance(v, str) else len(v)
        return (self.min is None or n >= self.min) and (self.max is None or n <= self.max)

    def describe(self, unit: str) -> str:
        if self.min is not None and self.max is not None:
            return f"{self.min} to {self.max} {unit}"
        if self.min is not None:
            return f"{self.min} or more {unit}"
        return f"at most {self.max} {unit}"


class FieldError(ValueError):
    """A field breaks a rule of its dataclass; raise it from ``__post_init__``.

    The loader re-raises it with the location of the field in front.
    """

    def __init__(self, field: str, expected: str, got: Any) -> None:
        self.field, self.expected, self.got = field, expected, got
        super().__init__(f"field {field!r}: expected {expected}; got {_show(got)}")


def load_dataclass(cls: type[T], data: Mapping[str, Any], *, where: str) -> T:
    """Build the dataclass ``cls`` from ``data``, strictly.

    Parameters
    ----------
    cls
        A dataclass (frozen, as a rule); its annotations say what is allowed.
    data
        A mapping from field names to JSON / YAML-like values.
    where
        What ``data`` is, for messages: ``"tasks file x.yaml, task 'a'"``.

    Raises
    ------
    ValueError
        Unknown key, missing required key, wrong type, value out of bounds or
        a :class:`FieldError` of ``__post_init__``: ``"<where>, field
        'a.b[2]': expected <what>; got <value>"``.
    TypeError
        ``cls`` is not a dataclass, or has an annotation this module does
        not understand (a programming error, not bad data).
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"load_dataclass needs a dataclass; got {cls!r}")
    return _load(cls, data, where, "")


def load_value(tp: Any, value: Any, *, where: str) -> Any:
    """:func:`load_dataclass` for any supported annotation, e.g. ``Mapping[str, float]``."""
    return _load(tp, value, where, "")


def describe(tp: Any) -> str:
    """What ``tp`` accepts, in words: ``"a list of 3 numbers"``, ``"a number > 0 or null"``."""
    return _describe(tp, plural=False)


# -- loading ------------------------------------------------------------------------------


def _at(where: str, path: str) -> str:
    return f"{where}, field {path!r}" if path else where


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= _MAX_SHOWN else text[: _MAX_SHOWN - 3] + "..."


def _child(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _wrong(tp: Any, value: Any, where: str, path: str) -> ValueError:
    return ValueError(f"{_at(where, path)}: expected {describe(tp)}; got {_show(value)}")


def _is_union(origin: Any) -> bool:
    return origin is Union or origin is types.UnionType


def _is_mapping(origin: Any) -> bool:
    return origin is dict or origin is Mapping


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls, include_extras=True)


def _load(tp: Any, value: Any, where: str, path: str) -> Any:
    origin = get_origin(tp)
    if origin is Annotated:
        base, *meta = get_args(tp)
        try:
            out = _load(base, value, where, path)
        except ValueError:
            if base in _NOUNS:  # say the bounds too
                raise _wrong(tp, value, where, path) from None
            raise
        if out is not None and not all(m.holds(out) for m in meta
                                       if isinstance(m, Bounds | Length)):
            raise _wrong(tp, value, where, path)
        return out
    if tp is Any:
        return value
    if tp is None or tp is type(None):
        if value is not None:
            raise _wrong(tp, value, where, path)
        return None
    if _is_union(origin):
        return _load_union(tp, value, where, path)
    if origin is Literal:
        if not any(type(value) is type(a) and value == a for a in get_args(tp)):
            raise _wrong(tp, value, where, path)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _wrong(tp, value, where, path)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _wrong(tp, value, where, path)
        return value
    if tp is float:
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value)):
            raise _wrong(tp, value, where, path)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _wrong(tp, value, where, path)
        return value
    if origin is tuple:
        return _load_tuple(tp, value, where, path)
    if _is_mapping(origin):
        key_t, val_t = get_args(tp) or (str, Any)
        if key_t is not str:
            raise TypeError(f"only string keys are supported; got {tp!r}")
        if not isinstance(value, Mapping):
            raise _wrong(tp, value, where, path)
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"{_at(where, path)}: expected {describe(tp)}; got the key "
                                 f"{_show(k)}")
            out[k] = _load(val_t, v, where, _child(path, k))
        return out
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _load_dataclass(tp, value, where, path)
    raise TypeError(f"unsupported annotation {tp!r} (at {_at(where, path)})")


def _load_tuple(tp: Any, value: Any, where: str, path: str) -> tuple:
    if not isinstance(value, list | tuple):
        raise _wrong(tp, value, where, path)
    args = get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        item_types = [args[0]] * len(value)
    else:
        if args == ((),):  # tuple[()]
            args = ()
        if len(value) != len(args):
            raise _wrong(tp, value, where, path)
        item_types = list(args)
    return tuple(_load(t, v, where, f"{path}[{i}]")
                 for i, (t, v) in enumerate(zip(item_types, value, strict=True)))


def _load_dataclass(cls: type, value: Any, where: str, path: str) -> Any:
    if not isinstance(value, Mapping):
        raise _wrong(cls, value, where, path)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    for key in value:
        if key not in names:
            raise ValueError(f"{_at(where, _child(path, str(key)))}: unknown field; allowed "
                             f"fields are {', '.join(names)}")
    for f in fields:
        required = (f.default is dataclasses.MISSING
                    and f.default_factory is dataclasses.MISSING)
        if required and f.name not in value:
            given = ", ".join(map(str, value)) or "none"
            raise ValueError(f"{_at(where, _child(path, f.name))}: required field is missing; "
                             f"given fields are {given}")
    hints = _hints(cls)
    kwargs = {k: _load(hints[k], v, where, _child(path, k)) for k, v in value.items()}
    try:
        return cls(**kwargs)
    except FieldError as exc:
        raise ValueError(f"{_at(where, _child(path, exc.field))}: expected {exc.expected}; "
                         f"got {_show(exc.got)}") from None
    except ValueError as exc:
        raise ValueError(f"{_at(where, path)}: {exc}") from None


# The kinds of JSON-like value, to pick the alternative of a union.
def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "str"
    if isinstance(value, Mapping):
        return "mapping"
    if isinstance(value, list | tuple):
        return "list"
    return "other"


_ALL_KINDS = frozenset({"null", "bool", "number", "str", "mapping", "list", "other"})


def _kinds(tp: Any) -> frozenset[str]:
    origin = get_origin(tp)
    if origin is Annotated:
        return _kinds(get_args(tp)[0])
    if tp is Any:
        return _ALL_KINDS
    if tp is None or tp is type(None):
        return frozenset({"null"})
    if _is_union(origin):
        return frozenset().union(*(_kinds(a) for a in get_args(tp)))
    if origin is Literal:
        return frozenset(_kind(a) for a in get_args(tp))
    if tp is bool:
        return frozenset({"bool"})
    if tp is int or tp is float:
        return frozenset({"number"})
    if tp is str:
        return frozenset({"str"})
    if origin is tuple:
        return frozenset({"list"})
    if _is_mapping(origin) or (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
        return frozenset({"mapping"})
    raise TypeError(f"unsupported annotation {tp!r}")


def _load_union(tp: Any, value: Any, where: str, path: str) -> Any:
    kind = _kind(value)
    options = [a for a in get_args(tp) if kind in _kinds(a)]
    if len(options) == 1:  # its own message is the precise one
        return _load(options[0], value, where, path)
    for option in options:
        try:
            return _load(option, value, where, path)
        except ValueError:
            continue
    raise _wrong(tp, value, where, path)


# -- descriptions -------------------------------------------------------------------------

_NOUNS = {int: ("an integer", "integers"), float: ("a number", "numbers"),
          str: ("a string", "strings"), bool: ("true or false", "booleans")}


def _describe(tp: Any, plural: bool) -> str:
    origin = get_origin(tp)
    if origin is Annotated:
        base, *meta = get_args(tp)
        lengths = [m for m in meta if isinstance(m, Length)]
        text = _describe_length(base, lengths[0], plural) if lengths else _describe(base, plural)
        for m in meta:
            if isinstance(m, Bounds):
                text = f"{text} {m.describe()}"
        return text
    if tp is Any:
        return "any values" if plural else "any value"
    if tp is None or tp is type(None):
        return "nulls" if plural else "null"
    if _is_union(origin):
        args = get_args(tp)
        rest = [a for a in args if a is not type(None)]
        parts = [_describe(a, plural) for a in rest]
        if len(rest) < len(args):
            parts.append("null")
        return " or ".join(parts)
    if origin is Literal:
        values = ", ".join(repr(a) for a in get_args(tp))
        if len(get_args(tp)) == 1:
            return values
        return f"values among {values}" if plural else f"one of {values}"
    if tp in _NOUNS:
        return _NOUNS[tp][plural]
    lists = "lists" if plural else "a list"
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"{lists} of {_describe(args[0], plural=True)}"
        if args in ((), ((),)):
            return "empty lists" if plural else "an empty list"
        if all(a == args[0] for a in args):
            return f"{lists} of {len(args)} {_describe(args[0], plural=True)}"
        return f"{lists} [{', '.join(_describe(a, plural=False) for a in args)}]"
    if _is_mapping(origin):
        val_t = (get_args(tp) or (str, Any))[1]
        return f"{'mappings' if plural else 'a mapping'} of names to {_describe(val_t, True)}"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        names = ", ".join(f.name for f in dataclasses.fields(tp) if f.init)
        return f"{'mappings' if plural else 'a mapping'} (fields: {names})"
    return repr(tp)


def _describe_length(base: Any, m: Length, plural: bool) -> str:
    if base is str:
        if m.min == 1 and m.max is None:
            return "non-empty strings" if plural else "a non-empty string"
        return f"{'strings' if plural else 'a string'} of {m.describe('characters')}"
    args = get_args(base)
    if get_origin(base) is tuple and len(args) == 2 and args[1] is Ellipsis:
        items = _describe(args[0], plural=True)
        return f"{'lists' if plural else 'a list'} of {m.describe(items)}"
    return f"{_describe(base, plural)} with {m.describe('items')}"
