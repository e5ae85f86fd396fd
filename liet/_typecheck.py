"""Values checked against type annotations: the one checker of both typed configs.

The training configs (:mod:`liet.train.config`) and the model parts' options
(:mod:`liet.models.config`) are dataclasses filled from YAML files and ``key=value``
overrides; :func:`fit_value` checks a value against a field's annotation and returns it
(ints widen to floats), or raises :class:`ValueTypeError` saying what was expected.
Sections (dataclasses, mappings) are the callers' business.

Example:
    >>> fit_value(3, float), fit_value([1, 2], tuple[int, int]), fit_value(None, str | None)
    (3.0, (1, 2), None)
    >>> fit_value("fast", bool)
    Traceback (most recent call last):
    ...
    liet._typecheck.ValueTypeError: expected bool, got str 'fast'
"""

from __future__ import annotations

import types
import typing
from typing import Any, Literal, Union

__all__ = ["ValueTypeError", "describe", "fit_value", "type_name"]


class ValueTypeError(TypeError):
    """A value that does not fit an annotation; ``expected`` names what would."""

    def __init__(self, message: str, expected: str) -> None:
        super().__init__(message)
        self.expected = expected


def type_name(tp: Any) -> str:
    """A readable name of an annotation: ``int``, ``str | null``, ``'fp32' | 'bf16'``."""
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(type_name(a) for a in typing.get_args(tp))
    if tp is type(None):
        return "null"
    if origin is not None:
        return getattr(origin, "__name__", str(tp))
    return getattr(tp, "__name__", str(tp))


def describe(value: Any) -> str:
    """``int 3``, ``str 'abc'``, ``null``: a value with its type, for error messages."""
    return f"{type(value).__name__} {value!r}" if value is not None else "null"


def _fail(value: Any, tp: Any, what: str | None = None) -> ValueTypeError:
    expected = what or type_name(tp)
    return ValueTypeError(f"expected {expected}, got {describe(value)}", expected)


def fit_value(value: Any, tp: Any, *, float_strings: bool = False) -> Any:
    """``value`` checked against the annotation ``tp`` (ints widen to float).

    Args:
        value: a YAML-like value (bool, int, float, str, None, list).
        tp: ``Any``, ``bool``, ``int``, ``float``, ``str``, a ``Literal``, a union (``X | None``),
            ``list[X]``, ``tuple[X, ...]``, ``tuple[X, Y]`` or any class (``isinstance``).
        float_strings: accept a string that parses as a float for ``float`` (YAML 1.1 reads
            ``1e-4``, without a dot, as a string).

    Raises:
        ValueTypeError: ``value`` does not fit ``tp`` (the message says what was expected;
            an item of a list names its index).
    """
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is not type(None):
                try:
                    return fit_value(value, arg, float_strings=float_strings)
                except ValueTypeError:
                    pass
        raise _fail(value, tp)
    if origin is Literal:
        if value in typing.get_args(tp) and not isinstance(value, bool):
            return value
        raise _fail(value, tp, f"one of {type_name(tp)}")
    if origin in (list, tuple) or tp in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise _fail(value, tp, "a list")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ValueTypeError(f"expected {len(args)} values, got {len(value)}",
                                     f"{len(args)} values")
            kinds = list(args)
        else:
            kinds = [args[0] if args else Any] * len(value)
        items = []
        for i, (v, kind) in enumerate(zip(value, kinds)):
            try:
                items.append(fit_value(v, kind, float_strings=float_strings))
            except ValueTypeError as e:
                raise ValueTypeError(f"[{i}]: {e}", e.expected) from None
        return tuple(items) if (origin or tp) is tuple else items
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if float_strings and isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
    elif tp is str:
        if isinstance(value, str):
            return value
    elif isinstance(tp, type):
        if isinstance(value, tp):
            return value
    else:
        raise TypeError(f"unsupported annotation {tp!r}")
    raise _fail(value, tp)
