"""Declared validation: option rules and table models give one sentence for the first problem."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, ClassVar

import pytest

from viewatlas.core.config import build_options
from viewatlas.core.errors import ConfigError
from viewatlas.core.validation import (
    FINITE,
    Fraction,
    Name,
    NonNegative,
    Positive,
    Share,
    Table,
    first_problem,
    integer,
    place,
    rule,
    validate_options,
)

if TYPE_CHECKING:
    from pathlib import Path

_BELOW_TEN = rule("below 10", lambda v: v < 10)
_TOPIC = rule("a topic", lambda v: bool(v), verb="name")


@dataclass(frozen=True)
class SonarOptions:
    quantum: NonNegative = 0.5
    share: Share = 0.5
    fraction: Fraction = 1.0
    sonars: Annotated[int, integer(1, 64)] = 24
    gain: Annotated[float, _BELOW_TEN, FINITE] = 2.0
    topic: Annotated[str, _TOPIC] = "/sonar"
    label: str = "plain fields declare nothing"


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"quantum": -1.0}, "option 'quantum' must be >= 0, not -1.0."),
        ({"quantum": math.nan}, "option 'quantum' must be a finite number, not nan."),
        ({"quantum": True}, "option 'quantum' must be a finite number, not True."),
        ({"share": 1.0}, "option 'share' must be below 1, not 1.0."),
        ({"fraction": 1.5}, "option 'fraction' must be in [0, 1], not 1.5."),
        ({"sonars": 0}, "option 'sonars' must be an integer from 1 to 64, not 0."),
        ({"sonars": 2.0}, "option 'sonars' must be an integer from 1 to 64, not 2.0."),
        ({"gain": math.inf}, "option 'gain' must be a finite number, not inf."),
        ({"gain": 10.0}, "option 'gain' must be below 10, not 10.0."),
        ({"topic": ""}, "option 'topic' must name a topic, not ''."),
    ],
)
def test_a_broken_rule_is_one_sentence_naming_the_option(
    values: dict[str, object], message: str
) -> None:
    with pytest.raises(ConfigError) as caught:
        validate_options(SonarOptions(**values), "sensor 'sonar'")  # type: ignore[arg-type]
    assert str(caught.value) == f"sensor 'sonar': {message}"
    assert caught.value.exit_status == 2


def test_valid_options_and_the_first_broken_field_in_declaration_order() -> None:
    validate_options(SonarOptions(), "sensor 'sonar'")
    with pytest.raises(ConfigError, match="option 'quantum'"):
        validate_options(SonarOptions(quantum=-1.0, sonars=0), "sensor 'sonar'")


def test_the_host_path_enforces_declared_rules_of_any_plugin() -> None:
    built = build_options(SonarOptions, {"sonars": 8}, "sensor 'sonar'")
    assert built.sonars == 8
    with pytest.raises(ConfigError, match=r"^sensor 'sonar': option 'sonars' must be an integer"):
        build_options(SonarOptions, {"sonars": 99}, "sensor 'sonar'")


@dataclass(frozen=True)
class Unresolvable:
    folder: Path | None = None  # Path is imported for type checkers only


def test_options_whose_annotations_do_not_resolve_are_left_alone() -> None:
    validate_options(Unresolvable(), "sensor 'x'")


class Inner(Table):
    what: ClassVar[str] = "the inner table"
    needs: ClassVar[str] = "an inner table needs size"
    size: Positive


class Outer(Table):
    what: ClassVar[str] = "a test file"
    needs: ClassVar[str] = "a test file needs name and inner"
    name: Name
    inner: Inner


@pytest.mark.parametrize(
    ("data", "sentence"),
    [
        ({"inner": {"size": 1}}, "name is missing; a test file needs name and inner."),
        ({"name": "", "inner": {"size": 1}}, "name is empty; it must be a non-empty string."),
        ({"name": "a", "inner": {"size": 0}}, "inner.size is 0; it must be greater than 0."),
        ({"name": "a", "inner": {}}, "inner.size is missing; an inner table needs size."),
        ({"name": "a", "inner": 3}, "inner must be a table, not an integer."),
        (
            {"name": "a", "inner": {"size": "x", "sise": 1}},
            "unknown key 'inner.sise' in the inner table; did you mean 'size'?",
        ),
    ],
)
def test_a_table_gives_its_first_problem_as_one_sentence(
    data: dict[str, object], sentence: str
) -> None:
    document, problem = first_problem(Outer, data)
    assert document is None and problem == sentence


def test_a_valid_table_and_places() -> None:
    document, problem = first_problem(Outer, {"name": "a", "inner": {"size": 2}})
    assert problem is None and isinstance(document, Outer) and document.inner.size == 2.0
    assert place(("obstacles", 2, "polygon", 3, 0)) == "obstacles[2].polygon[3][0]"
