"""The strict typed loader: every accepted form, every refusal and its message."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import pytest

from contactbench.typed import Bounds, FieldError, Length, describe, load_dataclass, load_value

W = "config x.json"


@dataclass(frozen=True)
class Inner:
    gain: float
    label: str = "a"


@dataclass(frozen=True)
class Pair:
    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not self.hi > self.lo:
            raise FieldError("hi", f"a number > lo ({self.lo:g})", self.hi)


@dataclass(frozen=True)
class Plain:
    def __post_init__(self) -> None:
        raise ValueError("always refused")


@dataclass(frozen=True)
class Everything:
    flag: bool
    count: int
    rate: float
    name: str
    mode: Literal["fast", "slow"]
    inner: Inner
    vector: tuple[float, ...] = ()
    triple: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mixed: tuple[int, str] = (0, "")
    rows: tuple[tuple[float, float], ...] = ()
    maybe: float | None = None
    choice: str | Inner = "x"
    weights: Mapping[str, float] = field(default_factory=dict)
    nested: dict[str, Inner] = field(default_factory=dict)
    anything: Any = None
    positive: Annotated[float, Bounds(gt=0)] = 1.0
    unit: Annotated[float, Bounds(ge=0, le=1)] = 0.5
    text: Annotated[str, Length(min=1)] = "t"
    some: Annotated[tuple[int, ...], Length(min=1, max=2)] = (1,)
    derived: int = field(init=False, default=0)


def _base(**over) -> dict:
    return {"flag": True, "count": 3, "rate": 0.5, "name": "n", "mode": "fast",
            "inner": {"gain": 2.0}, **over}


def _err(data, cls=Everything) -> str:
    with pytest.raises(ValueError) as exc:
        load_dataclass(cls, data, where=W)
    return str(exc.value)


# -- accepted forms ---------------------------------------------------------------------------


def test_scalars_literal_and_nested_dataclass_with_defaults():
    e = load_dataclass(Everything, _base(), where=W)
    assert (e.flag, e.count, e.rate, e.name, e.mode) == (True, 3, 0.5, "n", "fast")
    assert e.inner == Inner(2.0, "a") and e.vector == () and e.maybe is None
    assert dataclasses.is_dataclass(e) and e.__dataclass_params__.frozen


def test_an_int_is_a_float_but_stays_an_int_for_int():
    e = load_dataclass(Everything, _base(rate=2, inner={"gain": 1}), where=W)
    assert e.rate == 2.0 and type(e.rate) is float and type(e.inner.gain) is float
    assert type(e.count) is int


def test_tuples_from_lists_variadic_fixed_nested_and_mixed():
    e = load_dataclass(Everything, _base(vector=[1, 2.5], triple=(1, 2, 3), mixed=[4, "s"],
                                         rows=[[1, 2], [3, 4]]), where=W)
    assert e.vector == (1.0, 2.5) and e.triple == (1.0, 2.0, 3.0)
    assert e.mixed == (4, "s") and e.rows == ((1.0, 2.0), (3.0, 4.0))
    assert all(type(x) is float for x in e.vector)


def test_optional_and_unions_pick_the_alternative_of_the_value_kind():
    e = load_dataclass(Everything, _base(maybe=3, choice={"gain": 1.5}), where=W)
    assert e.maybe == 3.0 and e.choice == Inner(1.5)
    assert load_dataclass(Everything, _base(maybe=None, choice="y"), where=W).choice == "y"


def test_mappings_of_names_and_any():
    e = load_dataclass(Everything, _base(weights={"a": 1, "b": 0.5},
                                         nested={"k": {"gain": 1, "label": "z"}},
                                         anything={"free": [1, "form"]}), where=W)
    assert e.weights == {"a": 1.0, "b": 0.5} and type(e.weights) is dict
    assert e.nested == {"k": Inner(1.0, "z")} and e.anything == {"free": [1, "form"]}


def test_bounds_and_lengths_accept_values_inside():
    e = load_dataclass(Everything, _base(positive=1e-9, unit=1, text=" x ", some=[1, 2]),
                       where=W)
    assert (e.positive, e.unit, e.text, e.some) == (1e-9, 1.0, " x ", (1, 2))


def test_post_init_rules_pass_and_load_value_takes_any_annotation():
    assert load_dataclass(Pair, {"lo": 0, "hi": 1}, where=W) == Pair(0.0, 1.0)
    assert load_value(Mapping[str, float], {"a": 1}, where="--env-kwargs") == {"a": 1.0}
    assert load_value(tuple[int, ...], [1, 2], where="w") == (1, 2)


# -- refusals ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("over", "message"), [
    ({"flag": 1}, "field 'flag': expected true or false; got 1"),
    ({"count": 2.0}, "field 'count': expected an integer; got 2.0"),
    ({"count": True}, "field 'count': expected an integer; got True"),
    ({"rate": True}, "field 'rate': expected a number; got True"),
    ({"rate": "0.5"}, "field 'rate': expected a number; got '0.5'"),
    ({"rate": float("nan")}, "field 'rate': expected a number; got nan"),
    ({"rate": float("inf")}, "field 'rate': expected a number; got inf"),
    ({"name": 5}, "field 'name': expected a string; got 5"),
    ({"mode": "medium"}, "field 'mode': expected one of 'fast', 'slow'; got 'medium'"),
    ({"inner": 3}, "field 'inner': expected a mapping (fields: gain, label); got 3"),
    ({"inner": {"gain": "x"}}, "field 'inner.gain': expected a number; got 'x'"),
    ({"vector": 1.0}, "field 'vector': expected a list of numbers; got 1.0"),
    ({"vector": [1, "a"]}, "field 'vector[1]': expected a number; got 'a'"),
    ({"vector": "12"}, "field 'vector': expected a list of numbers; got '12'"),
    ({"triple": [1, 2]}, "field 'triple': expected a list of 3 numbers; got [1, 2]"),
    ({"mixed": [1, 2]}, "field 'mixed[1]': expected a string; got 2"),
    ({"mixed": [1]}, "field 'mixed': expected a list [an integer, a string]; got [1]"),
    ({"rows": [[1, 2], [3]]}, "field 'rows[1]': expected a list of 2 numbers; got [3]"),
    ({"maybe": "x"}, "field 'maybe': expected a number or null; got 'x'"),
    ({"choice": 3}, "field 'choice': expected a string or a mapping (fields: gain, label); "
     "got 3"),
    ({"choice": {"gain": "x"}}, "field 'choice.gain': expected a number; got 'x'"),
    ({"weights": [1]}, "field 'weights': expected a mapping of names to numbers; got [1]"),
    ({"weights": {"a": "b"}}, "field 'weights.a': expected a number; got 'b'"),
    ({"weights": {1: 2.0}}, "field 'weights': expected a mapping of names to numbers; got "
     "the key 1"),
    ({"nested": {"k": {"gian": 1}}}, "field 'nested.k.gian': unknown field; allowed fields "
     "are gain, label"),
    ({"positive": 0}, "field 'positive': expected a number > 0; got 0"),
    ({"positive": "1"}, "field 'positive': expected a number > 0; got '1'"),
    ({"unit": 1.5}, "field 'unit': expected a number >= 0 and <= 1; got 1.5"),
    ({"text": "  "}, "field 'text': expected a non-empty string; got '  '"),
    ({"some": []}, "field 'some': expected a list of 1 to 2 integers; got []"),
    ({"some": [1, 2, 3]}, "field 'some': expected a list of 1 to 2 integers; got [1, 2, 3]"),
])
def test_wrong_values_name_the_location_the_expectation_and_the_value(over, message):
    assert _err(_base(**over)) == f"{W}, {message}"


def test_unknown_keys_are_refused_with_the_allowed_ones():
    msg = _err(_base(speed=1))
    assert msg == (f"{W}, field 'speed': unknown field; allowed fields are flag, count, rate, "
                   "name, mode, inner, vector, triple, mixed, rows, maybe, choice, weights, "
                   "nested, anything, positive, unit, text, some")
    # init=False fields are not keys.
    assert "field 'derived': unknown field" in _err(_base(derived=1))
    assert _err({"gain": 1, "labl": "x"}, Inner) == (
        f"{W}, field 'labl': unknown field; allowed fields are gain, label")


def test_missing_required_keys_are_refused_with_what_was_given():
    assert _err({"label": "x"}, Inner) == (
        f"{W}, field 'gain': required field is missing; given fields are label")
    assert _err({}, Inner) == f"{W}, field 'gain': required field is missing; given fields "\
                              "are none"
    assert _err(_base(inner={})) == (
        f"{W}, field 'inner.gain': required field is missing; given fields are none")


def test_null_is_refused_where_the_annotation_has_no_none():
    assert _err(_base(rate=None)) == f"{W}, field 'rate': expected a number; got None"
    assert _err(_base(inner=None)).startswith(f"{W}, field 'inner': expected a mapping")


def test_the_top_level_must_be_a_mapping():
    assert _err([1, 2], Inner) == f"{W}: expected a mapping (fields: gain, label); got [1, 2]"


def test_post_init_field_errors_get_the_location():
    assert _err({"lo": 1, "hi": 0}, Pair) == f"{W}, field 'hi': expected a number > lo (1); "\
                                             "got 0.0"

    @dataclass(frozen=True)
    class Outer:
        pair: Pair

    assert _err({"pair": {"lo": 1, "hi": 0}}, Outer) == (
        f"{W}, field 'pair.hi': expected a number > lo (1); got 0.0")
    # Built directly, the rule still holds, without the location.
    with pytest.raises(ValueError, match=r"^field 'hi': expected a number > lo \(1\); got 0$"):
        Pair(1, 0)


def test_other_post_init_errors_get_the_location():
    assert _err({}, Plain) == f"{W}: always refused"


def test_long_values_are_shortened():
    msg = _err(_base(name=list(range(500))))
    assert msg.startswith(f"{W}, field 'name': expected a string; got [0, 1, 2")
    assert msg.endswith("...") and len(msg) < 250


def test_programming_errors_are_type_errors():
    with pytest.raises(TypeError, match="needs a dataclass"):
        load_dataclass(dict, {}, where=W)

    @dataclass(frozen=True)
    class Odd:
        items: list[int]

    with pytest.raises(TypeError, match="unsupported annotation"):
        load_dataclass(Odd, {"items": [1]}, where=W)
    with pytest.raises(TypeError, match="only string keys"):
        load_value(Mapping[int, float], {1: 2.0}, where=W)


def test_describe():
    assert describe(tuple[tuple[float, float, float], ...]) == "a list of lists of 3 numbers"
    assert describe(Annotated[int, Bounds(ge=2)] | None) == "an integer >= 2 or null"
    assert describe(Literal["a"]) == "'a'"
    assert describe(tuple[()]) == "an empty list"
    assert describe(Annotated[str, Length(min=2, max=4)]) == "a string of 2 to 4 characters"
    assert describe(Annotated[Mapping[str, bool], Length(max=3)]) == (
        "a mapping of names to booleans with at most 3 items")
