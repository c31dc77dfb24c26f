"""Tests of the type-hint driven document (de)serialization (planner.document), on toy classes."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from planner.document import OMIT_NONE, Document, document_fields, json_key
from planner.exceptions import PlannerError


@dataclass(frozen=True, slots=True)
class Plain:
    """A dataclass that is not a Document: read and written field by field."""

    a: int
    b: float


@dataclass(frozen=True, slots=True)
class Delegated:
    """A dataclass with its own as_dict/from_dict, which the document delegates to."""

    value: int

    def as_dict(self) -> dict[str, Any]:
        """Writes the value under another key."""
        return {"v": self.value}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Delegated:
        """Reads it back, rejecting anything else."""
        if set(data) != {"v"}:
            raise PlannerError("delegated wants exactly v", field="delegated")
        return cls(int(data["v"]))


@dataclass(frozen=True, slots=True)
class Item(Document):
    """A nested document with a renamed key and an omittable field."""

    src: str = field(metadata=json_key("from"))
    weight: float
    note: str | None = field(default=None, metadata=OMIT_NONE)

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError("weight must be non-negative")


@dataclass(frozen=True, slots=True)
class Box(Document):
    """A document using every kind of hint the reader knows."""

    name: str
    count: int
    flag: bool
    items: tuple[Item, ...]
    pair: tuple[int, str]
    table: dict[str, float]
    maybe: float | None
    either: int | str
    plain: Plain
    delegated: Delegated
    rows: tuple[tuple[float | None, ...], ...] = ()


def _box(**changes: Any) -> Box:
    values: dict[str, Any] = {
        "name": "box",
        "count": 2,
        "flag": True,
        "items": (Item("a", 1.5), Item("b", 0.0, note="light")),
        "pair": (3, "three"),
        "table": {"x": 1.0, "y": -2.5},
        "maybe": None,
        "either": "text",
        "plain": Plain(1, 2.0),
        "delegated": Delegated(7),
        "rows": ((1.0, None), (0.5, 2.0)),
    }
    return Box(**(values | changes))


def _error(data: Any) -> PlannerError:
    with pytest.raises(PlannerError) as err:
        Box.from_dict(data)
    return err.value


def test_round_trip_through_json_text() -> None:
    """as_dict writes JSON that from_dict reads back to an equal object."""
    box = _box()
    text = json.dumps(box.as_dict(), allow_nan=False)
    assert Box.from_dict(json.loads(text)) == box


def test_keys_omission_and_delegation_in_the_document() -> None:
    """json_key renames, OMIT_NONE drops None, a delegated dataclass writes its own dict."""
    doc = _box().as_dict()
    assert doc["items"] == [
        {"from": "a", "weight": 1.5},
        {"from": "b", "weight": 0.0, "note": "light"},
    ]
    assert doc["maybe"] is None
    assert doc["pair"] == [3, "three"]
    assert doc["plain"] == {"a": 1, "b": 2.0}
    assert doc["delegated"] == {"v": 7}
    assert doc["rows"] == [[1.0, None], [0.5, 2.0]]


def test_document_fields_lists_keys_and_hints() -> None:
    """document_fields gives name, JSON key, omission and requiredness in field order."""
    fields = document_fields(Item)
    assert [(f.name, f.key, f.omit_none, f.required) for f in fields] == [
        ("src", "from", False, True),
        ("weight", "weight", False, True),
        ("note", "note", True, False),
    ]
    assert fields[1].hint is float


def test_defaults_may_be_left_out() -> None:
    """A field with a default may be missing from the document."""
    doc = _box().as_dict()
    del doc["rows"]
    assert Box.from_dict(doc).rows == ()


def test_numpy_values_are_written_as_python() -> None:
    """numpy scalars and arrays in a field are written as plain numbers and lists."""
    doc = _box(count=np.int64(4), table={"x": np.float64(0.5)}, rows=np.eye(2)).as_dict()
    assert doc["count"] == 4 and type(doc["count"]) is int
    assert doc["rows"] == [[1.0, 0.0], [0.0, 1.0]]
    json.dumps(doc, allow_nan=False)


def test_unwritable_value_raises_type_error() -> None:
    """A value the document cannot hold is a TypeError on writing, not silent garbage."""
    with pytest.raises(TypeError, match="set"):
        _box(name={"a"}).as_dict()


@pytest.mark.parametrize(
    ("change", "field_path"),
    [
        ({"count": True}, "count"),
        ({"count": 2.0}, "count"),
        ({"flag": 1}, "flag"),
        ({"name": 5}, "name"),
        ({"maybe": "1.0"}, "maybe"),
        ({"either": 1.5}, "either"),
        ({"pair": [1]}, "pair"),
        ({"pair": [1, 2]}, "pair[1]"),
        ({"table": [1.0]}, "table"),
        ({"table": {"x": "1"}}, "table.x"),
        ({"items": {"from": "a"}}, "items"),
        ({"items": [{"from": "a", "weight": "heavy"}]}, "items[0].weight"),
        ({"items": [{"weight": 1.0}]}, "items[0].from"),
        ({"items": [{"from": "a", "weight": 1.0, "colour": "red"}]}, "items[0].colour"),
        ({"items": [{"from": "a", "weight": -1.0}]}, "items[0]"),
        ({"plain": {"a": 1.5, "b": 2.0}}, "plain.a"),
        ({"rows": [[1.0, "x"]]}, "rows[0][1]"),
    ],
)
def test_errors_name_the_field_path(change: dict[str, Any], field_path: str) -> None:
    """Mistyped, missing, unknown and invalid values raise PlannerError naming their path."""
    doc = _box().as_dict() | change
    err = _error(doc)
    assert err.field == field_path
    assert field_path.split("[")[0] in str(err)


def test_union_of_plain_types_takes_the_first_that_fits() -> None:
    """int | str reads an int as int and a string as str."""
    assert Box.from_dict(_box().as_dict() | {"either": 4}).either == 4
    assert Box.from_dict(_box().as_dict() | {"either": "4"}).either == "4"


def test_delegated_errors_pass_through() -> None:
    """A delegated from_dict's own PlannerError reaches the caller unchanged."""
    err = _error(_box().as_dict() | {"delegated": {"value": 7}})
    assert err.field == "delegated"


def test_long_values_are_shortened_in_the_message() -> None:
    """A large offending value is shown cut to about 60 characters."""
    err = _error(_box().as_dict() | {"name": list(range(100))})
    assert "..." in str(err)
    assert len(str(err)) < 140
