"""Declared validation: input tables and plugin options as typed declarations on pydantic,
and one formatter that turns the first error into one sentence.

A model declares what a table holds: its fields, with the types below (:data:`Number`,
:data:`Positive`, :data:`Name`, :data:`Flag`, :func:`numbers`, :data:`Points`,
:func:`tables`), and, as class variables, how messages name it (``what``) and what it needs
(``needs``). Every type raises an error whose message is the second half of the
sentence (``"must be a number, not a string"``); :func:`first_problem` puts the field's
place in front (``"robot.start must be an array [x, y, heading_deg], not 2 items"``). So a
check is written once, where the field is declared, and every message has the same form.

Plugin options are dataclasses; a field declares its rules in its annotation with
:func:`rule` (``Annotated[float, rule(">= 0", lambda v: v >= 0)]``, or the shared
:data:`NonNegative`, :data:`PositiveOption`, :data:`Share`, :data:`Fraction`,
:data:`FlagOption`, :func:`integer`, :func:`one_of`), and :func:`validate_options` checks an
options object against them: ``"inverse_memory 'kohonen': option 'ridge' must be a finite
number > 0, not 0.0."``. A relation between two options (one below another) stays a check of
the plugin's own. The framework's config tables declare their rules the same way
(:func:`first_rule_broken`).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from collections.abc import Callable
from typing import Annotated, Any, ClassVar, get_args, get_origin, get_type_hints

from pydantic import BaseModel, BeforeValidator, ConfigDict, TypeAdapter, ValidationError
from pydantic_core import ErrorDetails, PydanticCustomError

from viewatlas.core.errors import ConfigError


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


def _problem_of(error: ErrorDetails) -> str:
    """The second half of the sentence: a rule's own words, or pydantic's for a type this
    module does not declare."""
    return str(error["msg"]) if error["type"] == "problem" else f"is invalid: {error['msg']}"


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
    return f"{where} {_problem_of(error)}."


def first_rule_broken(model: type[BaseModel], data: object) -> tuple[str, str] | None:
    """The place and the problem (``"must be > 0, not 0.0"``) of the first field of ``data``
    that breaks a rule of ``model``, or ``None`` when every rule holds. For data whose keys
    and types were checked already (a merged configuration), so only rules remain."""
    try:
        model.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        return place(tuple(error["loc"])), _problem_of(error)
    return None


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


# -- plugin options ------------------------------------------------------------------------------


def rule(text: str, ok: Callable[[Any], bool], *, verb: str = "be") -> BeforeValidator:
    """A rule an option's value must follow, for its annotation: ``ok(value)`` is true, or
    the message says the option ``must {verb} {text}, not {value!r}`` (``verb="name"``:
    "must name a topic").

    Pydantic runs a field's rules from the last to the first, so the broadest comes last:
    ``Annotated[float, rule("below 1", ...), FINITE]`` says "a finite number" before "below 1".
    Make a rule a module constant, and name it in the annotation: under ``from __future__
    import annotations`` an annotation is evaluated in its class's namespace, where a lambda
    written inside it would not see the module's names.
    """

    def check(value: Any) -> Any:
        try:
            good = bool(ok(value))
        except (TypeError, ValueError):
            good = False
        if not good:
            raise _problem(f"must {verb} {text}, not {value!r}")
        return value

    return BeforeValidator(check)


def _real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def finite(value: object) -> bool:
    """Whether ``value`` is a finite int or float (never a boolean), for rules."""
    return _real(value) and math.isfinite(value)  # type: ignore[arg-type]


FINITE = rule("a finite number", finite)
"""The rule of a finite number (an int or a float, never a boolean)."""

NonNegative = Annotated[float, rule(">= 0", lambda v: v >= 0), FINITE]
"""An option that is a finite number >= 0."""

PositiveOption = Annotated[float, rule("> 0", lambda v: v > 0), FINITE]
"""An option that is a finite number > 0."""

Share = Annotated[float, rule("below 1", lambda v: v < 1), rule(">= 0", lambda v: v >= 0), FINITE]
"""An option that is a share: a finite number in [0, 1)."""

Fraction = Annotated[float, rule("in [0, 1]", lambda v: 0 <= v <= 1), FINITE]
"""An option that is a fraction: a finite number in [0, 1]."""

FlagOption = Annotated[bool, rule("true or false", lambda v: isinstance(v, bool))]
"""An option that is true or false."""


def integer(low: int, high: int | None = None) -> BeforeValidator:
    """The rule of an integer option ``>= low`` (and ``<= high``)."""
    text = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"
    return rule(
        text,
        lambda v: (
            isinstance(v, int)
            and not isinstance(v, bool)
            and v >= low
            and (high is None or v <= high)
        ),
    )


def at_most(high: float) -> BeforeValidator:
    """The rule of a count or size option ``<= high`` (a limit of
    :mod:`viewatlas.core.limits`); name it before the rule of its type and lower bound, which
    runs first: ``Annotated[int, at_most(MAX_BEAMS), integer(2)]``."""
    return rule(f"at most {high:g}", lambda v: v <= high)


@functools.cache
def _adapters(options_type: type) -> dict[str, TypeAdapter[Any]]:
    """A validator for each field that declares rules (an ``Annotated`` type); none when the
    annotations cannot be resolved (a name imported only for type checkers)."""
    try:
        hints = get_type_hints(options_type, include_extras=True)
    except (NameError, TypeError):
        return {}
    return {
        f.name: TypeAdapter(hints[f.name])
        for f in dataclasses.fields(options_type)
        if getattr(hints.get(f.name), "__metadata__", None)
    }


def one_of(choices: tuple[str, ...]) -> BeforeValidator:
    """The rule of an option that is one of ``choices``."""
    return rule(f"one of {', '.join(choices)}", lambda v: v in choices)


def validate_options(options: object, where: str, *, table: str | None = None) -> None:
    """Check an options dataclass against the rules its fields declare.

    Args:
        options: an instance of a plugin's options dataclass.
        where: how the message names the plugin (``"inverse_memory 'kohonen'"``).
        table: for the options of a config table of the framework (``"learner"``), name
            the key as ``learner.tr_hops`` instead.

    Raises:
        ConfigError: ``"{where}: option {name!r} must be ..., not ..."`` (or
            ``"{table}.{name} must be ..."``) for the first field, in declaration order,
            whose value breaks a rule.
    """
    options_type: type = type(options)
    for name, adapter in _adapters(options_type).items():
        try:
            adapter.validate_python(getattr(options, name))
        except ValidationError as exc:
            subject = f"{table}.{name}" if table else f"{where}: option {name!r}"
            raise ConfigError(f"{subject} {_problem_of(exc.errors()[0])}.") from None


__all__ = [
    "FINITE",
    "Flag",
    "FlagOption",
    "Fraction",
    "Name",
    "NonNegative",
    "Number",
    "Point",
    "Points",
    "Positive",
    "PositiveOption",
    "Share",
    "Table",
    "at_most",
    "finite",
    "first_problem",
    "first_rule_broken",
    "integer",
    "kind",
    "numbers",
    "one_of",
    "place",
    "rule",
    "tables",
    "validate_options",
]
