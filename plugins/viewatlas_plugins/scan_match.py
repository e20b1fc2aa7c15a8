"""The inverse memory ``scan-match``: the command between two views by aligning their outlines.

A real laser scan moves by any amount between two readings, and its singular points flicker
with clutter, so the per-distance-bin memory ``kohonen`` (tuned to the paper's small
commands) rarely finds a command between two recorded scans. ``scan-match`` answers the same
question egocentrically: it aligns the outline of view ``b`` (the points the encoder keeps,
``view_encoder.outline_points``) onto the outline of view ``a`` with a 2D point-to-point ICP,
started from a small grid of turns and moves inside the command limits, and reads the command
off the rigid transform that fits best. Nothing here is a map frame: the transform is view ``b``
seen from view ``a``, as the paper's "change of view", so it stays on the learning side of
the coordinate firewall.

The transform ``(dx, dy, dtheta)`` is where ``b``'s robot stands in ``a``'s frame. The paper's
command is ``turn = dtheta`` and ``move`` its displacement along the new heading; what lies
across that heading is the ``sideways`` part a single command cannot do.

**What it learns.** Training aligns every cause-and-effect pair, started from the executed
command with a generous tolerance, and learns the sensor's own scale of agreement: the inlier
tolerance is ``rms_factor`` times the median RMS residual of the aligned pairs (range noise,
beam spacing and outline subsampling together), floored at ``min_inlier_distance``; a point
at range ``r`` is an inlier within that plus ``range_fraction * r``.

**TR.** ``b`` is reachable from ``a`` when, aligned, at least ``min_overlap`` of ``b``'s
outline lies within the inlier distance of ``a``'s outline (and ``min_points`` points at
least), the fit's turn and move are inside the command limits widened by
``limit_tolerance``, and the sideways part is at most ``sideways_fraction`` of the largest
move. A view pair with no outline, or too few points, has no estimate.

The alignment itself is :mod:`viewatlas_plugins.alignment` (ICP compiled with numba).

Example:
    >>> import math
    >>> import numpy as np
    >>> from viewatlas.core.contracts import Code, CommandLimits, ComponentContext
    >>> wall = np.column_stack([np.full(40, 4.0), np.linspace(-3.0, 3.0, 40)])
    >>> side = np.column_stack([np.linspace(0.5, 4.0, 30), np.full(30, 3.0)])
    >>> room = np.vstack([wall, side]).astype(np.float32)
    >>> def code(points):
    ...     return Code("", np.empty((0, 2), np.float32), math.pi, 40.0, None, points)
    >>> moved = (room - np.array([0.3, 0.0], dtype=np.float32)).astype(np.float32)
    >>> context = ComponentContext(CommandLimits(math.radians(10), 0.5), np.random.default_rng(0))
    >>> memory = ScanMatch(ScanMatchOptions(), context)
    >>> command = memory.estimate(code(room), code(moved))
    >>> round(command.move, 3), abs(round(math.degrees(command.turn), 2))
    (0.3, 0.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    ZERO_COMMAND,
    Code,
    Command,
    CommandPair,
    ComponentContext,
    Reachability,
)
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import (
    Fraction,
    NonNegative,
    PositiveOption,
    integer,
    validate_options,
)
from viewatlas_plugins.alignment import Alignment, align, outline, start_grid

STATE_FORMAT = "viewatlas-scan-match-1"
"""The format tag of :meth:`ScanMatch.state`."""

_WHERE = "inverse_memory 'scan-match'"


@dataclass(frozen=True, slots=True)
class ScanMatchOptions:
    """The options of ``scan-match`` (the ``[inverse_memory]`` table when it is used).

    Lengths are in the views' units (metres on recorded logs).

    Attributes:
        iterations: ICP iterations from each start.
        turn_step_deg: the grid of starting turns covers the turn limit this finely.
        move_starts: starting moves, evenly from 0 to the move limit (at least 1: no move).
        rms_factor: the inlier tolerance learnt in training is this many times the median
            RMS residual of the aligned training pairs.
        range_fraction: a point at range ``r`` is an inlier within the tolerance plus this
            fraction of ``r`` (beams spread apart with range).
        min_inlier_distance: the inlier tolerance is never below this.
        min_overlap: TR needs this share of each view's outline within the inlier distance of
            the other's (the smaller of the two shares).
        min_points: an estimate needs this many outline points in each view, and TR this
            many inliers.
        limit_tolerance: TR widens the command limits by this fraction.
        sideways_fraction: TR allows a sideways part of at most this fraction of the move
            limit.
        max_pairs: training learns from at most this many pairs, evenly spread over those
            given (a median needs no more).
    """

    iterations: Annotated[int, integer(1, 10_000)] = 6
    turn_step_deg: PositiveOption = 10.0
    move_starts: Annotated[int, integer(1, 10_000)] = 2
    rms_factor: NonNegative = 2.5
    range_fraction: NonNegative = 0.01
    min_inlier_distance: NonNegative = 0.02
    min_overlap: Fraction = 0.6
    min_points: Annotated[int, integer(1, 10_000)] = 12
    limit_tolerance: NonNegative = 0.1
    sideways_fraction: NonNegative = 0.5
    max_pairs: Annotated[int, integer(1, 10_000)] = 500


class ScanMatch:
    """The ``scan-match`` inverse memory: ICP between the outlines of two views.

    Args:
        options: the memory's options.
        context: the command limits (the grid of starts and TR) and the memory's generator
            (unused: the alignment is deterministic).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    def __init__(self, options: ScanMatchOptions, context: ComponentContext) -> None:
        validate_options(options, _WHERE)
        self.options = options
        self.context = context
        self.max_turn = context.limits.max_turn
        self.max_move = context.limits.max_move
        self.inlier_distance = options.min_inlier_distance
        self.trained_pairs = 0
        self._starts = self._grid()

    def _grid(self) -> NDArray[np.float64]:
        """The starting transforms: turns across the turn limit, moves from 0 to the limit."""
        o = self.options
        return start_grid(
            self.max_turn, self.max_move, math.radians(o.turn_step_deg), o.move_starts
        )

    @property
    def trained(self) -> bool:
        """Whether the memory has learnt its inlier tolerance from pairs."""
        return self.trained_pairs > 0

    def align(
        self, a: Code, b: Code, starts: NDArray[np.float64] | None = None
    ) -> Alignment | None:
        """The best alignment of ``b``'s outline onto ``a``'s (from ``starts``, by default the
        grid over the command limits), or ``None`` without outlines of ``min_points``."""
        pa, pb = outline(a), outline(b)
        least = self.options.min_points
        if pa is None or pb is None or len(pa) < least or len(pb) < least:
            return None
        return align(
            pa,
            pb,
            self._starts if starts is None else starts,
            self.options.iterations,
            self.inlier_distance,
            self.options.range_fraction,
            min(a.fov, b.fov),
        )

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Learn the inlier tolerance from cause-and-effect pairs, each aligned from its own
        executed command.

        Raises:
            ConfigError: no pair has outlines to align (the encoder keeps none: set
                ``view_encoder.outline_points``).
        """
        saved = self.inlier_distance
        # generous while the sensor's own scale is unknown
        self.inlier_distance = max(self.options.min_inlier_distance, 0.1 * self.max_move, 0.3)
        residuals = []
        if len(pairs) > self.options.max_pairs:
            chosen = np.linspace(0, len(pairs) - 1, self.options.max_pairs).round().astype(int)
            pairs = [pairs[i] for i in chosen]
        for pair in pairs:
            c = pair.command
            start = np.array([[c.turn, c.move * math.cos(c.turn), c.move * math.sin(c.turn)]])
            fit = self.align(pair.before, pair.after, start)
            if fit is not None and fit.inliers:
                residuals.append(fit.rms)
        if not residuals:
            self.inlier_distance = saved
            raise ConfigError(
                "scan-match found no pair of views with outlines to learn from; set "
                "view_encoder.outline_points (for example 64)."
            )
        self.inlier_distance = max(
            self.options.min_inlier_distance,
            self.options.rms_factor * float(np.median(residuals)),
        )
        self.trained_pairs = len(residuals)

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The command estimated to turn view ``a`` into view ``b`` (not clipped to the
        limits), the zero command for equal codes, or ``None`` without an alignment."""
        if a is b or a.equals(b):
            return ZERO_COMMAND
        fit = self.align(a, b)
        return None if fit is None else fit.command

    def reachable(self, a: Code, b: Code) -> Reachability:
        """The test on reachability of view ``b`` from view ``a`` by one command.

        Returns:
            The decision, the command of the best alignment, its RMS inlier distance as the
            residual, and its inlier count as ``matched``.
        """
        if a is b or a.equals(b):
            return Reachability(True, ZERO_COMMAND, 0.0, 0 if a.outline is None else len(a.outline))
        fit = self.align(a, b)
        if fit is None:
            return Reachability(False, None)
        command = fit.command
        o = self.options
        tol = o.limit_tolerance
        ok = (
            fit.mutual_overlap >= o.min_overlap
            and fit.inliers >= o.min_points
            and abs(command.turn) < self.max_turn * (1.0 + tol)
            and -tol * self.max_move <= command.move < self.max_move * (1.0 + tol)
            and abs(fit.sideways) <= o.sideways_fraction * self.max_move
        )
        assert fit.masks is not None
        (in_a, seen_a), (in_b, seen_b) = fit.masks
        # points explained both ways, among those the other view can see
        matched = int(min((in_a & seen_a).sum(), (in_b & seen_b).sum()))
        return Reachability(ok, command, fit.rms, matched, fit.sideways)

    def state(self) -> dict[str, Any]:
        """What was learnt: the inlier distance and how many pairs it came from."""
        return {
            "format": STATE_FORMAT,
            "inlier_distance": self.inlier_distance,
            "trained_pairs": self.trained_pairs,
            "max_turn": self.max_turn,
            "max_move": self.max_move,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`state` returned.

        Raises:
            ValueError: ``state`` is not a ``scan-match`` state.
        """
        if state.get("format") != STATE_FORMAT:
            raise ValueError(f"not a scan-match memory state (format {state.get('format')!r})")
        distance = float(state["inlier_distance"])
        pairs = int(state["trained_pairs"])
        if not (math.isfinite(distance) and distance > 0 and pairs >= 0):
            raise ValueError("scan-match state: inlier_distance must be > 0, trained_pairs >= 0")
        self.inlier_distance = distance
        self.trained_pairs = pairs


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the inverse memory ``scan-match``."""
    registry.add(
        "scan-match",
        ScanMatch,
        options=ScanMatchOptions,
        summary="egocentric ICP between the outlines of two views (recorded scans of any motion)",
        capabilities=("deterministic",),
    )


__all__ = ["STATE_FORMAT", "ScanMatch", "ScanMatchOptions"]
