"""The heavy-change test ``overlap``: THC by what each view's outline leaves unexplained.

The paper's heavy change is a qualitative change in the flow of views: objects appear or
vanish. ``levenshtein`` finds it in the string of singular points, which suits the
simulator's clean polygons; on a real laser scan, clutter makes the singular points flicker
(on the Intel log about 30 % of neighbouring scans 5 cm apart differ by a heavy change under
``levenshtein``, and 90 % of scans 1 m apart). ``overlap`` looks at the geometry itself.

1. **Align.** The outline of view ``b`` (the points the encoder keeps,
   ``view_encoder.outline_points``) is aligned onto view ``a``'s by ICP
   (:mod:`viewatlas_plugins.alignment`), from a grid of starts covering ``motion_commands``
   commands of motion.
2. **Explain.** A point of either view is explained when the other view, aligned, has a point
   within ``tolerance + range_fraction * r``. A point that falls outside the other view's
   field of view under the alignment costs nothing: it entered or left the field of view.
3. **Weigh.** Each unexplained point costs ``min(1, (near_range / r) ** range_power)``: near
   objects appearing or vanishing cost most, far ones little (the weighting of ``levenshtein``,
   on points instead of symbols).
4. **Decide.** The score is the larger of the two views' unexplained costs, each divided by
   that view's number of points: a share in ``[0, 1]``. Heavy change when it exceeds
   ``threshold``.

Views with fewer than ``min_points`` points each cannot be aligned: all their points are
unexplained (two equal codes are never a heavy change). The prescription is empty: this test
edits no string. Codes without an outline (``view_encoder.outline_points = 0``) are a
configuration error, said in one sentence.

Example:
    >>> import math
    >>> import numpy as np
    >>> from viewatlas.core.contracts import Code, CommandLimits, ComponentContext
    >>> wall = np.column_stack([np.full(40, 4.0), np.linspace(-3.0, 3.0, 40)])
    >>> def code(points):
    ...     return Code("", np.empty((0, 2), np.float32), math.pi, 40.0, None,
    ...                 np.asarray(points, dtype=np.float32))
    >>> context = ComponentContext(CommandLimits(math.radians(10), 0.5), np.random.default_rng(0))
    >>> thc = Overlap(OverlapOptions(), context)
    >>> thc.compare(code(wall), code(wall - [0.2, 0.0])).heavy  # 20 cm closer
    False
    >>> door = np.column_stack([np.linspace(1.0, 3.5, 30), np.full(30, -1.0)])
    >>> thc.compare(code(wall), code(np.vstack([wall, door]))).heavy  # a near wall appears
    True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Code, ComponentContext, HeavyChange
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import (
    NonNegative,
    PositiveOption,
    Share,
    integer,
    validate_options,
)
from viewatlas_plugins.alignment import align, outline, start_grid

_WHERE = "heavy_change 'overlap'"


@dataclass(frozen=True, slots=True)
class OverlapOptions:
    """The options of ``overlap`` (the ``[heavy_change]`` table when it is used).

    Lengths are in the views' units (metres on recorded logs).

    Attributes:
        threshold: heavy change when the score (the unexplained, weighted share) exceeds this.
        tolerance: a point is explained within this distance at range 0 ...
        range_fraction: ... plus this fraction of its range.
        near_range: unexplained points nearer than this cost 1, farther ones less ...
        range_power: ... ``(near_range / r) ** range_power``.
        motion_commands: the starts of the alignment cover this many commands of motion.
        turn_step_deg: the grid of starting turns is this fine.
        iterations: ICP iterations.
        min_points: views with fewer points are not aligned (all their points unexplained).
    """

    threshold: Share = 0.35
    tolerance: NonNegative = 0.15
    range_fraction: NonNegative = 0.01
    near_range: NonNegative = 4.0
    range_power: NonNegative = 1.0
    motion_commands: PositiveOption = 1.0
    turn_step_deg: PositiveOption = 10.0
    iterations: Annotated[int, integer(1, 10_000)] = 6
    min_points: Annotated[int, integer(1, 10_000)] = 12


class Overlap:
    """The ``overlap`` heavy-change test: the weighted share of each outline the other leaves
    unexplained, after aligning them.

    Args:
        options: the test's options.
        context: the command limits (the alignment's starts) and the test's generator
            (unused: the test is deterministic).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    def __init__(self, options: OverlapOptions, context: ComponentContext) -> None:
        validate_options(options, _WHERE)
        self.options = options
        self.context = context
        k = options.motion_commands
        self._starts = start_grid(
            context.limits.max_turn * k,
            context.limits.max_move * k,
            math.radians(options.turn_step_deg),
            2,
        )

    def _cost(self, points: NDArray[np.float64], unexplained: NDArray[np.bool_]) -> float:
        """The weighted share of ``points`` left unexplained."""
        if not len(points):
            return 0.0
        o = self.options
        r = np.hypot(points[unexplained, 0], points[unexplained, 1])
        if o.near_range > 0:
            w = np.minimum(1.0, (o.near_range / np.maximum(r, 1e-9)) ** o.range_power)
        else:
            w = np.ones_like(r)
        return float(w.sum()) / len(points)

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """THC of two codes by their outlines; equal codes are never a heavy change."""
        if a is b or a.equals(b):
            return HeavyChange(False, 0.0)
        o = self.options
        pa, pb = outline(a), outline(b)
        if pa is None or pb is None:
            raise ConfigError(
                f"{_WHERE} compares outlines, and the view encoder keeps none: set "
                f"view_encoder.outline_points (for example 96)."
            )
        if len(pa) < o.min_points or len(pb) < o.min_points:
            lost_a = np.ones(len(pa), dtype=np.bool_)
            lost_b = np.ones(len(pb), dtype=np.bool_)
        else:
            fov = min(a.fov, b.fov)
            fit = align(pa, pb, self._starts, o.iterations, o.tolerance, o.range_fraction, fov)
            assert fit.masks is not None
            (in_a, seen_a), (in_b, seen_b) = fit.masks
            # what left or entered the field of view costs nothing (levenshtein's edge zone)
            lost_a, lost_b = seen_a & ~in_a, seen_b & ~in_b
        score = max(self._cost(pa, lost_a), self._cost(pb, lost_b))
        return HeavyChange(score > o.threshold, score)

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """:meth:`compare` of ``a`` with each of ``others``."""
        return [self.compare(a, b) for b in others]


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the heavy-change test ``overlap``."""
    registry.add(
        "overlap",
        Overlap,
        options=OverlapOptions,
        summary="the weighted share of each view's outline the other leaves unexplained (ICP)",
        capabilities=("deterministic",),
    )


__all__ = ["Overlap", "OverlapOptions"]
