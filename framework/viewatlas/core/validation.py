"""Declared validation: input tables as typed pydantic models, and one formatter that turns
the first error into one sentence.

A model declares what a table holds: its fields, with the types below
(:data:`Number`, :data:`Positive`, :data:`Name`, :data:`Flag`, :func:`numbers`,
:func:`points`), and, as class variables, how messages name it (``what``) and what it
needs (``needs``). Every type raises an error whose message is the second half of the
sentence (``"must be a number, not a string"``); :func:`first_problem` puts the field's
place in front (``"robot.start must be an array [x, y, heading_deg], not 2 items"``). So a
check is written once, where the field is declared, and every message has the same form.
"""

from __future__ import annotations

import difflib
import math
from typing import Annotated, Any, ClassVar, get_args, get_origin

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError
from pydantic_core import ErrorDetails, PydanticCustomError


def kind(value: object) -> str:
    """The TOML type of ``value``, with its article, for messages."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


def _problem(text: str) -> PydanticCustomError:
    return PydanticCustomError("problem", "{text}", {"text": text})


def _number(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _problem(f"must be a number, not {kind(value)}")
    number = float(value)
    if not math.isfinite(number):
        raise _problem(f"is {number}; it must be a finite number")
    return number


def _positive(value: object) -> float:
    number = _number(value)
    if number <= 0.0:
        raise _problem(f"is {number:g}; it must be greater than 0")
    return number


def _name(value: object) -> str:
    if not isinstance(value, str):
        raise _problem(f"must be a string, not {kind(value)}")
    if not value.strip():
        raise _problem("is empty; it must be a non-empty string")
    return value


def _flag(value: object) -> bool:
    if not isinstance(value, bool):
        raise _problem(f"must be true or false, not {kind(value)}")
    return value


Number = Annotated[float, BeforeValidator(_number)]
"""A finite number (an integer or a float, never a boolean)."""

Positive = Annotated[float, BeforeValidator(_positive)]
"""A finite number greater than 0."""

Name = Annotated[str, BeforeValidator(_name)]
"""A non-empty string."""

Flag = Annotated[bool, BeforeValidator(_flag)]
"""``true`` or ``false``."""


def _shape(count: int, shape: str) -> BeforeValidator:
    """The check that a value is an array of exactly ``count`` items, described as
    ``shape`` in its message."""

    def check(value: object) -> tuple[Any, ...]:
        if not isinstance(value, list) or len(value) != count:
            got = f"{len(value)} items" if isinstance(value, list) else kind(value)
            raise _problem(f"must be an array {shape}, not {got}")
        return tuple(value)

    return BeforeValidator(check)


def numbers(count: int, shape: str) -> Any:
    """The type of an array of exactly ``count`` finite numbers, described as ``shape``
    (``"[x, y, heading_deg]"``)."""
    return Annotated[tuple[(Number,) * count], _shape(count, shape)]  # type: ignore[misc]


Point = Annotated[tuple[Number, Number], _shape(2, "[x, y]")]
"""An ``[x, y]`` point."""


def _point_list(value: object) -> list[Any]:
    if not isinstance(value, list):
        raise _problem(f"must be an array of [x, y] points, not {kind(value)}")
    return value


Points = Annotated[list[Point], BeforeValidator(_point_list)]
"""An array of ``[x, y]`` points."""


def tables(field: str) -> BeforeValidator:
    """The check that an array of tables is one, written ``[[field]]`` in TOML."""

    def check(value: object) -> list[Any]:
        if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
            raise _problem(
                f"must be an array of tables (write each as [[{field}]]), not {kind(value)}"
            )
        return value

    return BeforeValidator(check)


class Table(BaseModel):
    """A table of an input file: unknown keys are errors.

    Class variables:
        what: how a message names the table (``"the robot table"``; empty: by its place,
            such as ``obstacles[2]``).
        needs: what a missing key's message says the table needs.
        refused: keys a reader may expect but the table refuses, with the reason.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    what: ClassVar[str] = ""
    needs: ClassVar[str] = ""
    refused: ClassVar[dict[str, str]] = {}


def place(loc: tuple[int | str, ...]) -> str:
    """``("obstacles", 2, "polygon")`` as ``obstacles[2].polygon``."""
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def _table_at(model: type[Table], loc: tuple[int | str, ...]) -> type[Table]:
    """The model of the table that holds the field at ``loc``."""
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        annotation = model.model_fields[str(part)].annotation
        for candidate in (annotation, *get_args(annotation)):
            inner = get_args(candidate) if get_origin(candidate) is not None else ()
            for item in (candidate, *inner):
                if isinstance(item, type) and issubclass(item, Table):
                    model = item
                    break
    return model


def _sentence(model: type[Table], error: ErrorDetails) -> str:
    loc = tuple(error["loc"])
    where = place(loc)
    table = _table_at(model, loc)
    kind_ = error["type"]
    if kind_ == "problem":
        return f"{where} {error['msg']}."
    if kind_ == "missing":
        return f"{where} is missing; {table.needs}."
    if kind_ == "extra_forbidden":
        key = str(loc[-1])
        what = table.what or place(loc[:-1])
        if key in table.refused:
            return f"{key} is not allowed in {what}; {table.refused[key]}."
        allowed = list(table.model_fields)
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"it takes {', '.join(allowed)}."
        return f"unknown key {where!r} in {what}; {hint}"
    if kind_ == "model_type":
        return f"{where} must be a table, not {kind(error['input'])}."
    return f"{where}: {error['msg']}."  # a type this module does not declare


def first_problem(model: type[Table], data: object) -> tuple[Table | None, str | None]:
    """Validate ``data`` against ``model``: the table, or the first problem as a sentence.

    Unknown keys come first, as a reader fixes a misspelt key before its value; then the
    fields in the order the model declares them.
    """
    try:
        return model.model_validate(data), None
    except ValidationError as exc:
        errors = exc.errors()
        errors.sort(key=lambda e: e["type"] != "extra_forbidden")
        return None, _sentence(model, errors[0])


__all__ = [
    "Flag",
    "Name",
    "Number",
    "Point",
    "Points",
    "Positive",
    "Table",
    "first_problem",
    "kind",
    "numbers",
    "place",
    "tables",
]
