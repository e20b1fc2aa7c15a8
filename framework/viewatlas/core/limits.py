"""The limits of what viewatlas reads, in one place, checked before anything is allocated.

A file or value past one of these is a mistake (or an attack) rather than a world, a config, a
model or a log anyone records: each limit is far above what the shipped worlds, the default
config, a learnt model or the Radish and Freiburg logs use, and below what would exhaust the
memory or the time of a run. ``docs/config.md``, ``docs/worlds.md`` and ``docs/replay.md`` list
them for users.

:func:`check_document` checks a parsed TOML or JSON document (nesting, number magnitudes) with
an explicit stack, so a document nested too deeply for Python's recursion still gets one
sentence; :func:`parse_guarded` turns the parsers' own failures on such input (a
``RecursionError``, an integer of more than 4300 digits) into the same sentence.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

from viewatlas.core.errors import UserError

MAX_TEXT_BYTES = 16 * 1024 * 1024
"""The largest world file, PNG world image or config file read: 16 MiB."""

MAX_MODEL_BYTES = 256 * 1024 * 1024
"""The largest model file read: 256 MiB."""

MAX_NESTING = 32
"""The deepest nesting of arrays and tables in a TOML or JSON document (a world's polygons
nest 4 deep, a model 7)."""

MAX_MAGNITUDE = 1e15
"""The largest absolute value of a finite number in a document, a ``--set`` value or a log
(``inf`` and ``nan`` are left to the rules of each field)."""

MAX_WORLD_SIZE = 1e6
"""The largest workspace ``size`` of a world, in world units."""

MIN_WORLD_SIZE = 1e-3
"""The smallest workspace ``size`` of a world, in world units."""

MAX_POLYGON_VERTICES = 5_000
"""The most vertices one obstacle polygon may have."""

MAX_WORLD_VERTICES = 20_000
"""The most vertices all the obstacles of a world may have together."""

MAX_OBSTACLES = 5_000
"""The most obstacles a world may have (a PNG world's image included)."""

MAX_ROUTES = 100
"""The most routes a world may have."""

MAX_ROUTE_POINTS = 1_000
"""The most leading points one route may have."""

MAX_IMAGE_SIDE = 8192
"""The widest and tallest image read or rendered: a PNG world, the camera's frame."""

MAX_IMAGE_PIXELS = 4096 * 4096
"""The most pixels of an image read or rendered (supersampled pixels for the camera)."""

MAX_DPI = 600
"""The highest resolution of the images a run draws, dots per inch (a figure of 8 inches is
then 4800 pixels a side)."""

MAX_BEAMS = 100_000
"""The most beams of a view: a sensor's ``beams``, the readings of one scan of a log."""

MAX_TRAINING_PAIRS = 1_000_000
"""The most training or held-out pairs of the inverse memory's training stage."""


_E = TypeVar("_E", bound=UserError)
_T = TypeVar("_T")


def too_deep(what: str) -> str:
    """The sentence for a document nested past :data:`MAX_NESTING`."""
    return f"{what} nests arrays or tables more than {MAX_NESTING} deep (the limit)"


def parse_guarded(parse: Callable[[], _T], what: str, error: type[_E]) -> _T:
    """Run ``parse`` (a TOML or JSON parser on one text), then :func:`check_document` on its
    result.

    Raises:
        UserError: ``error`` with one sentence when the parser recurses too deeply or meets an
            integer too long to convert, or the document breaks a limit.
    """
    try:
        data = parse()
    except RecursionError:
        raise error(f"{too_deep(what)}.") from None
    except ValueError as exc:
        if "digits" in str(exc) or "integer string conversion" in str(exc):
            raise error(
                f"{what} holds an integer too long to read; numbers must be at most "
                f"{MAX_MAGNITUDE:g} in size."
            ) from None
        raise
    check_document(data, what, error)
    return data


def check_document(data: Any, what: str, error: type[_E]) -> None:
    """Check a parsed document's nesting and numbers, without recursion.

    Raises:
        UserError: ``error`` naming the first place nested past :data:`MAX_NESTING` or holding
            a finite number of magnitude over :data:`MAX_MAGNITUDE`.
    """
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        node, depth, where = stack.pop()
        if isinstance(node, dict):
            if depth >= MAX_NESTING:
                raise error(f"{too_deep(what)}.")
            for key, value in node.items():
                stack.append((value, depth + 1, f"{where}.{key}" if where else str(key)))
        elif isinstance(node, list | tuple):
            if depth >= MAX_NESTING:
                raise error(f"{too_deep(what)}.")
            for i, value in enumerate(node):
                stack.append((value, depth + 1, f"{where}[{i}]"))
        elif isinstance(node, int | float) and not isinstance(node, bool):
            problem = magnitude_problem(node)
            if problem is not None:
                raise error(f"{what}: {where or 'the value'} {problem}.")


def magnitude_problem(value: float) -> str | None:
    """Why a number breaks :data:`MAX_MAGNITUDE` (``"is 1e+20; ..."``), or ``None``."""
    if isinstance(value, int):
        if -MAX_MAGNITUDE <= value <= MAX_MAGNITUDE:
            return None
        digits = len(str(abs(value))) if value.bit_length() < 4000 else "thousands of"
        return f"has {digits} digits; numbers must be at most {MAX_MAGNITUDE:g} in size"
    if not math.isfinite(value) or abs(value) <= MAX_MAGNITUDE:
        return None
    return f"is {value:g}; numbers must be at most {MAX_MAGNITUDE:g} in size"


def check_size(size: int, limit: int, what: str, error: type[_E]) -> None:
    """Raise ``error`` when a file of ``size`` bytes is larger than ``limit``."""
    if size > limit:
        raise error(f"{what} is {size / 2**20:.1f} MiB; the limit is {limit / 2**20:.0f} MiB.")


__all__ = [
    "MAX_BEAMS",
    "MAX_DPI",
    "MAX_IMAGE_PIXELS",
    "MAX_IMAGE_SIDE",
    "MAX_MAGNITUDE",
    "MAX_MODEL_BYTES",
    "MAX_NESTING",
    "MAX_OBSTACLES",
    "MAX_POLYGON_VERTICES",
    "MAX_ROUTES",
    "MAX_ROUTE_POINTS",
    "MAX_TEXT_BYTES",
    "MAX_TRAINING_PAIRS",
    "MAX_WORLD_SIZE",
    "MAX_WORLD_VERTICES",
    "MIN_WORLD_SIZE",
    "check_document",
    "check_size",
    "magnitude_problem",
    "parse_guarded",
    "too_deep",
]
