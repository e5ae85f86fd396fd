"""liet._typecheck: the one value checker of the training configs and the part options."""

from typing import Any, Literal

import pytest

from liet._typecheck import ValueTypeError, describe, fit_value, type_name


@pytest.mark.parametrize("value, tp, expected", [
    (3, float, 3.0), (True, bool, True), (2, int, 2), ("a", str, "a"), (None, int | None, None),
    ("bf16", Literal["fp32", "bf16"], "bf16"), ([1, 2], list[int], [1, 2]),
    ([1, 2.5], tuple[int, float], (1, 2.5)), ([1, 2, 3], tuple[int, ...], (1, 2, 3)),
    ({"k": 1}, Any, {"k": 1}),
])
def test_fits(value, tp, expected):
    out = fit_value(value, tp)
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize("value, tp, message", [
    ("abc", int, "expected int, got str 'abc'"),
    (True, int, "expected int, got bool True"),  # a bool is not a number here
    (1, bool, "expected bool, got int 1"),
    ("fp16", Literal["fp32", "bf16"], "expected one of 'fp32' | 'bf16', got str 'fp16'"),
    (3, str | None, "expected str | null, got int 3"),
    (3, list[int], "expected a list, got int 3"),
    ([1, "x"], list[int], "[1]: expected int, got str 'x'"),
    ([1], tuple[int, int], "expected 2 values, got 1"),
])
def test_misfits_say_what_was_expected(value, tp, message):
    with pytest.raises(ValueTypeError) as e:
        fit_value(value, tp)
    assert str(e.value) == message and isinstance(e.value, TypeError)


def test_float_strings_only_when_asked():
    assert fit_value("1e-4", float, float_strings=True) == 1e-4
    with pytest.raises(ValueTypeError):
        fit_value("1e-4", float)
    with pytest.raises(ValueTypeError):
        fit_value("fast", float, float_strings=True)


def test_names():
    assert type_name(int | None) == "int | null" and type_name(list[int]) == "list"
    assert describe(None) == "null" and describe(3) == "int 3"
