"""Codes in the layout of the default encoder ``singular-points``, built by hand.

Columns: bearing, range, near, far, vertex angle, left face, right face; each code carries its
outline (its symbols' points in the robot frame, and a step's far point), so that a test comparing
views by their geometry sees it. The unit tests of the levenshtein heavy-change test use them to
pin its costs on exact, hand-made cases; the conformance kit itself encodes real views instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import BEARING, RANGE, Code

_FAR = 3
"""The descriptor column of a step's far range in the ``singular-points`` layout."""


def code_of(
    symbols: str,
    points: Sequence[Sequence[float]],
    *,
    fov: float = math.pi,
    max_range: float = 141.4,
) -> Code:
    """A code in the ``singular-points`` layout from ``(bearing_deg, range[, far])`` points.

    A step (U, D) gets its near range and far range (``far`` or twice the range); a vertex
    (T, O) a vertex angle of 90 degrees and faces of 10 units. The code's outline, for tests
    that compare views by their geometry, is :func:`outline_of` its symbols and rows.
    """
    rows = np.zeros((len(symbols), 7), dtype=np.float64)
    for k, (letter, point) in enumerate(zip(symbols, points, strict=True)):
        bearing, r = float(point[0]), float(point[1])
        rows[k, BEARING] = math.radians(bearing)
        rows[k, RANGE] = r
        rows[k, 2] = r
        if letter in "UD":
            rows[k, _FAR] = float(point[2]) if len(point) > 2 else 2.0 * r
        else:
            rows[k, _FAR] = r
            rows[k, 4] = math.radians(90.0)
            rows[k, 5:7] = 10.0
    descriptors = rows.astype(np.float32)
    return Code(symbols, descriptors, fov, max_range, None, outline_of(symbols, descriptors))


def outline_of(symbols: str, rows: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """The outline of a code in the ``singular-points`` layout: each symbol's point
    ``x = r cos b, y = r sin b`` in the robot frame (bearing ``b``, range ``r``), and for a
    step (U, D) also its far point, at the far range on the same bearing; in scan order, as
    an ``(m, 2)`` float32 array.
    """
    points: list[tuple[float, float]] = []
    for letter, row in zip(symbols, rows, strict=True):
        bearing = float(row[BEARING])
        c, s = math.cos(bearing), math.sin(bearing)
        points.append((float(row[RANGE]) * c, float(row[RANGE]) * s))
        if letter in "UD":
            points.append((float(row[_FAR]) * c, float(row[_FAR]) * s))
    return np.array(points, dtype=np.float32).reshape(-1, 2)


def heavy_change_codes() -> list[Code]:
    """The kit's codes: a short flow of views one small command apart, and special cases.

    The flow: a room corner far to the right, a near block ahead whose right edge slides and
    whose far side changes, a far vertex, then a near object appearing from behind the block
    (a heavy change for any sensible test); then an empty code, a code of one symbol at the
    edge of the field of view, and a full-circle code.
    """
    flow = [
        code_of("ODUT", [(-40, 45), (-8, 9, 30), (12, 9, 40), (50, 70)]),
        code_of("ODUT", [(-41, 44), (-8.5, 8.7, 30), (12.5, 8.7, 41), (50.5, 69)]),
        code_of("ODTT", [(-42, 43), (-9, 8.4, 30), (13, 8.4), (51, 68)]),
        code_of(
            "ODUDUT",
            [(-43, 42), (-9.5, 8.1, 30), (13.5, 8.1, 14), (20, 10, 30), (28, 10.5, 42), (52, 67)],
        ),
        code_of(
            "ODUDUT",
            [(-44, 41), (-10, 7.8, 29), (14, 7.8, 14), (21, 9.6, 29), (29, 10, 41), (53, 66)],
        ),
    ]
    special = [
        code_of("", []),
        code_of("T", [(87, 20)]),
        code_of("UDTO", [(-170, 5, 9), (-60, 5, 9), (30, 12), (120, 30)], fov=2 * math.pi),
    ]
    return flow + special


def perturbed_codes(codes: Sequence[Code], count: int, seed: int = 0) -> list[Code]:
    """``count`` variants of ``codes``: bearings and ranges jittered, symbols dropped, seeded.

    A variant of a code with an outline gets the outline of its jittered rows
    (:func:`outline_of`).
    """
    rng = np.random.default_rng(seed)
    variants = []
    for k in range(count):
        base = codes[k % len(codes)]
        rows = np.array(base.descriptors, dtype=np.float64)
        keep = np.ones(len(base), dtype=bool)
        if len(base) > 1 and rng.random() < 0.3:
            keep[rng.integers(len(base))] = False
        rows[:, BEARING] += rng.normal(0.0, math.radians(1.0), len(base))
        rows[:, RANGE:4] *= rng.uniform(0.97, 1.03, (len(base), 1))
        symbols = "".join(c for c, k2 in zip(base.symbols, keep, strict=True) if k2)
        kept = rows[keep].astype(np.float32)
        variants.append(
            Code(
                symbols,
                kept,
                base.fov,
                base.max_range,
                base.compass,
                None if base.outline is None else outline_of(symbols, kept),
            )
        )
    return variants
