"""The default view encoder ``singular-points``: a range image becomes a string of singular points.

The paper (section 2.3) codes a view as "a string of singular points, that is ... discontinuities
of the first or second derivative of the range image", from the alphabet {STEP UP, STEP DOWN,
ANGLE TOWARD ROBOT, ANGLE OUTWARD ROBOT}, each with an extended descriptor. Here:

* a **step** (:data:`~viewatlas.core.contracts.STEP_UP` ``"U"``,
  :data:`~viewatlas.core.contracts.STEP_DOWN` ``"D"``) is a jump between neighbouring beams
  larger than a range-adaptive threshold
  ``max(step_abs, step_rel * near) + step_spacing * near * (bearing gap)``. ``"U"`` when the range
  increases in scan order (increasing bearing), ``"D"`` when it decreases. A jump whose far point
  continues the near surface's line (a wall seen at a grazing angle) is not a step. A transition
  between a return and a no-return beam is a step whose far range is the max range;
* an **angle** (:data:`~viewatlas.core.contracts.ANGLE_TOWARD` ``"T"``,
  :data:`~viewatlas.core.contracts.ANGLE_OUTWARD` ``"O"``) is a polygon vertex found in Cartesian
  space (``x = r cos b``, ``y = r sin b``) inside each step-free run of returns, by recursive line
  splitting with a tolerance ``split_tol_abs + split_tol_rel * r`` that grows with range, then
  merging of near-collinear faces. ``"T"`` when the vertex is convex as seen from the robot
  (locally nearest), ``"O"`` when concave (locally farthest).

Each symbol has a float32 descriptor row with :data:`COLUMNS` columns: ``[bearing, range, near,
far, vertex_angle, left_len, right_len]`` (see :data:`NEAR` ... :data:`RIGHT_LEN`). The field of
view's edges are not singular points: nothing is emitted at the first or last beam itself, and
the heavy-change test decides from the bearings what an object near an edge weighs. A full-circle
view is not wrapped: the pair (last beam, first beam) is never a step.

Example:
    >>> import math
    >>> import numpy as np
    >>> from viewatlas.core.contracts import CommandLimits, ComponentContext, View
    >>> bearings = np.radians(np.arange(-60.0, 61.0))  # 121 beams, one a degree
    >>> wall = np.where(np.abs(bearings) < math.radians(10), 5.0, 20.0)  # x = 5 before x = 20
    >>> ranges = wall / np.cos(bearings)
    >>> context = ComponentContext(CommandLimits(0.07, 3.0), np.random.default_rng(0))
    >>> code = SingularPoints(SingularPointsOptions(), context).encode(View(ranges, bearings, 50.0))
    >>> code.symbols
    'DU'
    >>> [[round(float(v), 3) for v in row] for row in code.descriptors[:, [BEARING, NEAR, FAR]]]
    [[-0.166, 5.062, 20.309], [0.166, 5.062, 20.309]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import cv2
import numpy as np
from numba import njit
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    ANGLE_OUTWARD,
    ANGLE_TOWARD,
    BEARING,
    RANGE,
    STEP_DOWN,
    STEP_UP,
    Code,
    ComponentContext,
    View,
)
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import FINITE, NonNegative, integer, rule, validate_options

NEAR = 2
"""Descriptor column: the near range of a step (the range itself for an angle)."""
FAR = 3
"""Descriptor column: the far range of a step (max range beside a no-return; the range for an
angle)."""
VERTEX_ANGLE = 4
"""Descriptor column: the angle between the two faces at a vertex, radians in ``(0, pi)``
(``pi`` minus the turn of the boundary); 0 for a step."""
LEFT_LEN = 5
"""Descriptor column: the length of the face before the point in scan order (lower bearings;
to its left in the code string), world units; 0 beside a no-return."""
RIGHT_LEN = 6
"""Descriptor column: the length of the face after the point in scan order (higher bearings;
to its right in the code string), world units; 0 beside a no-return."""
COLUMNS = 7
"""The number of descriptor columns."""

_WHERE = "view_encoder 'singular-points'"
_MAX_MERGE_ROUNDS = 8
_NO_POINTS = np.empty((0, 2), dtype=np.float32)
_REFINE = 0.25
"""Runs whose range varies more than ``1 / _REFINE`` times are split beam by beam."""


# The rules of the options (module constants: an annotation is evaluated in its class's
# namespace, where a lambda would not see this module's names).
_BELOW_180 = rule("below 180", lambda v: v < 180.0)
_NON_NEGATIVE = rule(">= 0", lambda v: v >= 0)


@dataclass(frozen=True, slots=True)
class SingularPointsOptions:
    """The options of ``singular-points`` (the ``[view_encoder]`` table of the config).

    Lengths are in world units; the defaults are tuned on the paper world (size 100, 181 beams
    over 180 degrees), with and without 1 % range noise (``docs/encoder.md`` gives the figures).

    Attributes:
        step_abs: the smallest jump between neighbouring beams that can be a step.
        step_rel: the step threshold's part proportional to the near range (a fraction).
        step_spacing: the step threshold's part proportional to the near range times the
            bearing gap between the beams (radians): a surface seen obliquely jumps by
            ``r * gap * tan(incidence)`` between beams.
        graze_tol_abs: the constant part of the collinearity tolerance that rejects steps on
            walls seen at a grazing angle.
        graze_tol_rel: its part proportional to the range.
        split_tol_abs: the constant part of the line-splitting tolerance.
        split_tol_rel: its part proportional to the range: a point farther than
            ``split_tol_abs + split_tol_rel * r`` from the chord splits it.
        angle_min_deg: the smallest turn of the boundary (degrees) that makes a vertex;
            neighbouring faces that turn less are merged.
        min_face_beams: the beam intervals each face of a vertex needs. Where two split points
            are closer than that (the corner lies between two beams and both were marked),
            the one standing out more is kept: dropping both lost the vertex
            (``docs/encoder.md``).
        short_face_gain: lets a face at the end of a run (beside a step or a no-return) have
            a single beam interval when that beam lies off the other face's line by more
            than this many split tolerances; 0 (the default) disables it: on the paper loop
            it added flicker (``docs/encoder.md``).
        outline_points: keep up to this many of the view's returns, evenly by beam, as the
            code's outline (points in the robot frame) for view-to-view scan matching (the
            ``scan-match`` inverse memory); 0 (the default) keeps none.
    """

    step_abs: NonNegative = 0.5
    step_rel: NonNegative = 0.08
    step_spacing: NonNegative = 2.0
    graze_tol_abs: NonNegative = 0.05
    graze_tol_rel: NonNegative = 0.02
    split_tol_abs: NonNegative = 0.05
    split_tol_rel: NonNegative = 0.05
    angle_min_deg: Annotated[float, _BELOW_180, _NON_NEGATIVE, FINITE] = 35.0
    min_face_beams: Annotated[int, integer(1, 1 << 16)] = 2
    short_face_gain: NonNegative = 0.0
    outline_points: Annotated[int, integer(0, 1 << 16)] = 0


def _validate(options: SingularPointsOptions) -> None:
    """Raise :class:`ConfigError` with one sentence for the first option out of range: the
    rules its fields declare, then the relations between options."""
    validate_options(options, _WHERE)
    if options.split_tol_abs == 0 and options.split_tol_rel == 0:
        raise ConfigError(
            f"{_WHERE}: options 'split_tol_abs' and 'split_tol_rel' must not both be 0 "
            f"(every noisy beam would become a vertex)."
        )


class SingularPoints:
    """The ``singular-points`` view encoder: steps and polygon vertices of a range image.

    Args:
        options: the encoder's options.
        context: the command limits and the encoder's generator (unused: encoding is
            deterministic).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    def __init__(self, options: SingularPointsOptions, context: ComponentContext) -> None:
        _validate(options)
        self.options = options
        self.context = context
        self._params = np.array(
            [
                options.step_abs,
                options.step_rel,
                options.step_spacing,
                options.graze_tol_abs,
                options.graze_tol_rel,
                options.split_tol_abs,
                options.split_tol_rel,
                math.cos(math.radians(options.angle_min_deg)),
                options.min_face_beams,
                options.short_face_gain,
            ],
            dtype=np.float64,
        )
        self._source: NDArray[np.float64] | None = None
        self._beams = _Beams(np.zeros(2))

    def _beams_of(self, bearings: NDArray[np.float64]) -> _Beams:
        """The per-beam constants of ``bearings``, computed once per sensor."""
        if bearings is not self._source:
            if not (
                bearings.shape == self._beams.bearings.shape
                and np.array_equal(bearings, self._beams.bearings)
            ):
                self._beams = _Beams(bearings)
            self._source = bearings
        return self._beams

    def _outline(
        self, x: NDArray[np.float64], y: NDArray[np.float64], ret: NDArray[np.bool_]
    ) -> NDArray[np.float32] | None:
        """Up to ``outline_points`` returns as ``(m, 2)`` points, evenly by beam, or ``None``."""
        keep = self.options.outline_points
        if not keep:
            return None
        index = np.flatnonzero(ret)
        if index.shape[0] > keep:
            index = index[np.linspace(0, index.shape[0] - 1, keep).round().astype(np.intp)]
        return np.column_stack([x[index], y[index]]).astype(np.float32)

    def encode(self, view: View) -> Code:
        """Encode ``view`` as its singular points in scan order.

        Args:
            view: the view (not changed).

        Returns:
            The code: symbols from {U, D, T, O} and float32 descriptors of :data:`COLUMNS`
            columns, with the view's field of view, max range and compass reading.

        Raises:
            ValueError: the view's ranges and bearings differ in shape.
        """
        o = self.options
        bearings = np.asarray(view.bearings, dtype=np.float64)
        n = bearings.shape[0]
        fov = float(bearings[-1] - bearings[0]) if n else 0.0
        max_range = float(view.max_range)
        # With no singular point, a code that keeps outlines keeps an empty one: a test that
        # compares outlines then sees "nothing in sight", not "this encoder keeps none".
        empty = None if not o.outline_points else np.empty((0, 2), dtype=np.float32)
        if n < 4:
            return _code("", np.empty((0, COLUMNS)), fov, max_range, view.compass, empty)
        beams = self._beams_of(bearings)
        # A fresh writeable float64 copy: the kernel is compiled for that one array type.
        raw = np.array(view.ranges, dtype=np.float64)
        if raw.shape != bearings.shape:
            raise ValueError(
                f"{_WHERE}: a view of {bearings.shape} bearings has ranges of shape {raw.shape}"
            )
        points, state = _encode_runs(raw, max_range, beams.cos, beams.sin, beams.gap, self._params)
        first, last, eps_run = state[8], state[9], state[10]
        if not state[0].size:  # no beam has a return
            return _code("", np.empty((0, COLUMNS)), fov, max_range, view.compass, empty)
        # OpenCV's line splitting of every long run, with its farthest beam's tolerance.
        kept: list[NDArray[np.float32]] = []
        for a, e, eps in zip(first.tolist(), last.tolist(), eps_run.tolist(), strict=True):
            split = np.asarray(cv2.approxPolyDP(points[a : e + 1], eps, False), np.float32)
            if split.shape[0] > 2:
                kept.append(split.reshape(-1, 2)[1:-1])
        inner = np.concatenate(kept) if kept else _NO_POINTS
        rows, chars = _encode_faces(
            state, inner, beams.bearings, beams.mid, beams.low, beams.high, self._params
        )
        outline = None
        if o.outline_points:
            r, x, y = state[0], state[1], state[2]
            outline = self._outline(x, y, r < max_range)
        return Code(chars.tobytes().decode("ascii"), rows, fov, max_range, view.compass, outline)


class _Beams:
    """Per-beam constants of a sensor's bearings: unit directions, gaps, vertex clamps."""

    def __init__(self, bearings: NDArray[np.float64]) -> None:
        b = np.array(bearings, dtype=np.float64)
        self.bearings = b
        self.cos = np.cos(b)
        self.sin = np.sin(b)
        self.gap = np.diff(b)
        self.mid = b[:-1] + 0.5 * self.gap  # beam j spans [mid[j - 1], mid[j]]
        # A vertex found at beam j lies within half a beam of it (0.45 keeps symbols strictly
        # ordered when two vertices or a vertex and a step are one beam apart).
        self.low = b.copy()
        self.low[1:] -= 0.45 * self.gap
        self.high = b.copy()
        self.high[:-1] += 0.45 * self.gap


# -- the compiled kernel ---------------------------------------------------------------------
#
# One pass over the beams, compiled by numba. Every step mirrors, operation for operation, the
# array version this replaced (kept in tests/singular_points_reference.py), so
# that every code is bit-identical: the same IEEE operations in the same order, the same
# tie-breaking, cv2.approxPolyDP's own arithmetic (float32 points, double sums), and numpy's
# pairwise summation where a sum spans beams.

_State = tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.bool_],
    NDArray[np.bool_],
    NDArray[np.float64],
    NDArray[np.intp],
    NDArray[np.intp],
    NDArray[np.intp],
    NDArray[np.intp],
    NDArray[np.float64],
    NDArray[np.bool_],
]
"""What the first half of encoding leaves the second: ``(r, x, y, starts, ends, tol, left,
right, first, last, eps_run, deep)``: ranges (no-returns at the max range), points, run starts
and ends, line-splitting tolerances, the steps' beams on either side, and the long runs."""
_Runs = tuple[NDArray[np.float32], _State]
_STEP_ABS, _STEP_REL, _STEP_SPACING, _GRAZE_ABS, _GRAZE_REL = 0, 1, 2, 3, 4
_SPLIT_ABS, _SPLIT_REL, _COS_TURN_MIN, _MIN_FACE, _SHORT_GAIN = 5, 6, 7, 8, 9
_CODE_U, _CODE_D, _CODE_T, _CODE_O = (
    ord(c) for c in (STEP_UP, STEP_DOWN, ANGLE_TOWARD, ANGLE_OUTWARD)
)


@njit(cache=True, error_model="numpy")
def _pairwise_sum(a: NDArray[np.float64], lo: int, n: int) -> float:  # pragma: no cover
    """``a[lo : lo + n].sum()`` as numpy sums it (pairwise, eight accumulators a block)."""
    if n < 8:
        res: float = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return float(res)
    half = n // 2
    half -= half % 8
    total: float = _pairwise_sum(a, lo, half) + _pairwise_sum(a, lo + half, n - half)
    return total


@njit(cache=True, error_model="numpy")
def _np_min(a: float, b: float) -> float:  # pragma: no cover
    """``np.minimum(a, b)``: a NaN wins."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@njit(cache=True, error_model="numpy")
def _np_max(a: float, b: float) -> float:  # pragma: no cover
    """``np.maximum(a, b)``: a NaN wins."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True, error_model="numpy")
def _encode_runs(
    raw: NDArray[np.float64],
    max_range: float,
    cos_b: NDArray[np.float64],
    sin_b: NDArray[np.float64],
    gap: NDArray[np.float64],
    prm: NDArray[np.float64],
) -> _Runs:  # pragma: no cover
    """The first half of encoding one view of at least four beams (ranges and bearings alike
    in shape): its points, steps and runs, and the runs that line splitting splits. Between the
    halves, OpenCV's ``approxPolyDP`` splits those runs (:meth:`SingularPoints.encode`).

    Returns:
        ``(points, state)``: the beams' points as float32 rows ``(x, y)`` for OpenCV, and the
        state :func:`_encode_faces` goes on from (see :data:`_Runs`); no run when no beam has
        a return.
    """
    n = raw.shape[0]
    m1 = n - 1
    step_abs = prm[_STEP_ABS]
    step_rel = prm[_STEP_REL]
    step_spacing = prm[_STEP_SPACING]
    split_abs = prm[_SPLIT_ABS]
    split_rel = prm[_SPLIT_REL]
    ret = np.empty(n, np.bool_)
    r = np.empty(n)
    x = np.empty(n)
    y = np.empty(n)
    any_ret = False
    for i in range(n):
        ok = raw[i] < max_range
        ret[i] = ok
        any_ret = any_ret or ok
        r[i] = raw[i] if ok else max_range
        x[i] = r[i] * cos_b[i]
        y[i] = r[i] * sin_b[i]
    if not any_ret:
        return _no_runs(n)

    # -- steps between neighbouring beams
    both = np.empty(m1, np.bool_)
    jump = np.empty(m1, np.bool_)
    any_jump = False
    for i in range(m1):
        both[i] = ret[i] and ret[i + 1]
        near = _np_min(r[i], r[i + 1])
        threshold = _np_max(step_abs, step_rel * near) + step_spacing * near * gap[i]
        jump[i] = both[i] and abs(r[i + 1] - r[i]) > threshold
        any_jump = any_jump or jump[i]
    if any_jump:
        _reject_grazing(jump, r, x, y, ret, prm[_GRAZE_ABS], prm[_GRAZE_REL])
    step = np.empty(m1, np.bool_)
    for i in range(m1):
        step[i] = jump[i] or (ret[i] != ret[i + 1])
    step[0] = False
    step[m1 - 1] = False
    left = np.empty(m1, np.intp)
    right = np.empty(m1, np.intp)
    k = _steps(step, r, ret, gap, step_abs, step_rel, step_spacing, left, right)

    # -- runs of returns without a step, and their polygon faces
    starts = np.empty(n, np.bool_)
    ends = np.empty(n, np.bool_)
    starts[0] = ret[0]
    ends[n - 1] = ret[n - 1]
    for i in range(m1):
        inside = both[i] and not step[i]
        starts[i + 1] = ret[i + 1] and not inside
        ends[i] = ret[i] and not inside
    tol = np.empty(n)
    for i in range(n):
        tol[i] = split_abs + split_rel * r[i]
    first, last, eps_run, deep = _long_runs(starts, ends, r, ret, split_abs, split_rel)
    points = np.empty((n, 2), np.float32)
    for i in range(n):
        points[i, 0] = x[i]
        points[i, 1] = y[i]
    return points, (r, x, y, starts, ends, tol, left[:k], right[:k], first, last, eps_run, deep)


@njit(cache=True, error_model="numpy")
def _no_runs(n: int) -> _Runs:  # pragma: no cover
    """The state of a view without a return: no run."""
    f = np.empty(0)
    i = np.empty(0, np.intp)
    m = np.empty(0, np.bool_)
    return np.empty((0, 2), np.float32), (f, f, f, m, m, f, i, i, i, i, f, m)


@njit(cache=True, error_model="numpy")
def _encode_faces(
    state: _State,
    inner: NDArray[np.float32],
    b: NDArray[np.float64],
    mid: NDArray[np.float64],
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    prm: NDArray[np.float64],
) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:  # pragma: no cover
    """The second half of encoding a view, after OpenCV split its long runs: the points
    ``inner`` OpenCV kept inside them (float32 rows ``(x, y)``) become face ends, faces are
    refined, fitted and merged, and the symbols assembled.

    Returns:
        The float32 descriptor rows and the symbols' character codes, in scan order.
    """
    r, x, y, starts, ends, tol, left, right, first, last, _, deep = state
    k = left.shape[0]
    breaks = _split_pieces(starts, ends, x, y, tol, first, last, deep, inner, mid)

    vertex, turn, vx, vy, ending, starting = _faces(breaks, starts, ends, x, y, tol, prm)

    # -- assemble the symbols in scan order
    mv = vertex.shape[0]
    rows = np.empty((k + mv, COLUMNS), np.float32)
    chars = np.empty(k + mv, np.uint8)
    s = 0
    q = 0
    for row in range(k + mv):
        if s < k and (q >= mv or left[s] + right[s] <= 2 * vertex[q]):
            a = left[s]
            e = right[s]
            ra = r[a]
            re = r[e]
            step_near = _np_min(ra, re)
            rows[row, BEARING] = 0.5 * (b[a] + b[e])
            rows[row, RANGE] = step_near
            rows[row, NEAR] = step_near
            rows[row, FAR] = _np_max(ra, re)
            rows[row, VERTEX_ANGLE] = 0.0
            rows[row, LEFT_LEN] = ending[a]
            rows[row, RIGHT_LEN] = starting[e]
            chars[row] = _CODE_U if re > ra else _CODE_D
            s += 1
        else:
            v = vertex[q]
            # The corner lies within half a beam of the beam that split the faces.
            vb = _np_min(_np_max(math.atan2(vy[q], vx[q]), low[v]), high[v])
            vr = math.sqrt(vx[q] * vx[q] + vy[q] * vy[q])
            rows[row, BEARING] = vb
            rows[row, RANGE] = vr
            rows[row, NEAR] = vr
            rows[row, FAR] = vr
            rows[row, VERTEX_ANGLE] = math.pi - abs(turn[q])
            rows[row, LEFT_LEN] = ending[v]
            rows[row, RIGHT_LEN] = starting[v]
            chars[row] = _CODE_T if turn[q] < 0 else _CODE_O
            q += 1
    return rows, chars


@njit(cache=True, error_model="numpy")
def _reject_grazing(
    jump: NDArray[np.bool_],
    r: NDArray[np.float64],
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    ret: NDArray[np.bool_],
    graze_abs: float,
    graze_rel: float,
) -> None:  # pragma: no cover
    """Clear the jumps between pairs (i, i + 1) that lie on a wall seen at a grazing angle.

    Such a wall jumps by ``r * gap * tan(incidence)`` from beam to beam, which passes any step
    threshold near 90 degrees of incidence, but its points stay on one line. A pair is on a
    wall when four consecutive beams around it are collinear: its two beams and one more on
    each side, or its near beam and the three beams on the far side (the far surface continues
    back to the near point; the near side may be another object's edge, as in a staircase of
    steps behind it). Beam ``j`` is collinear with its two neighbours when each neighbour lies
    within ``graze_tol_abs + graze_tol_rel * r`` of the line through ``j`` and the other
    neighbour, beyond ``j``.
    """
    n = r.shape[0]
    line = np.zeros(n + 2, np.bool_)  # line[j + 1]: beam j on the line of j - 1, j + 1
    for j in range(1, n - 1):
        dx0 = x[j] - x[j - 1]
        dy0 = y[j] - y[j - 1]
        dx1 = x[j + 1] - x[j]
        dy1 = y[j + 1] - y[j]
        seg0 = math.sqrt(dx0 * dx0 + dy0 * dy0)
        seg1 = math.sqrt(dx1 * dx1 + dy1 * dy1)
        cross = abs(dx0 * dy1 - dy0 * dx1)
        dot = dx0 * dx1 + dy0 * dy1
        line[j + 1] = (
            cross <= (graze_abs + graze_rel * r[j + 1]) * seg0
            and cross <= (graze_abs + graze_rel * r[j - 1]) * seg1
            and dot > 0
            and ret[j - 1]
            and ret[j]
            and ret[j + 1]
        )
    for i in range(n - 1):
        if jump[i]:
            centre = line[i + 1] and line[i + 2]
            # The near beam and three far beams: i .. i + 3 (near i) or i - 2 .. i + 1.
            near_first = r[i] < r[i + 1]
            far_side = (line[i + 2] and line[i + 3]) if near_first else (line[i] and line[i + 1])
            if centre or far_side:
                jump[i] = False


@njit(cache=True, error_model="numpy")
def _steps(
    step: NDArray[np.bool_],
    r: NDArray[np.float64],
    ret: NDArray[np.bool_],
    gap: NDArray[np.float64],
    step_abs: float,
    step_rel: float,
    step_spacing: float,
    left: NDArray[np.intp],
    right: NDArray[np.intp],
) -> int:  # pragma: no cover
    """Write the steps' beams on their lower-bearing and higher-bearing sides to ``left`` and
    ``right`` in scan order; return how many.

    The two steps around a lone beam (a run of one beam) become at most one. A surface seen by
    a single beam between two steps (the tip of an object, a staircase of steps, a gap in a
    wall one beam wide, a noise spike) comes and goes from one view to the next. The beams on
    either side of a chain of such lone beams decide: one step between them when their ranges
    jump (``"D D"`` becomes ``"D"``), none when they do not (``"U D"`` around a one-beam gap,
    or ``"D U"`` around a one-beam pole, vanish).
    """
    m1 = step.shape[0]
    n = m1 + 1
    drop = np.zeros(n, np.bool_)
    merged = np.full(n, -1, np.intp)  # merged[a]: the far side of the step replacing a chain
    i = 0
    while i < m1 - 1:
        if not (step[i] and step[i + 1]):
            i += 1
            continue
        j = i
        while j + 2 < m1 and step[j + 1] and step[j + 2]:
            j += 1
        a = i  # the chain of lone beams i + 1 .. j + 1
        last = j + 1
        e = last + 1
        drop[a : last + 1] = True
        keep = True
        if ret[a] and ret[e]:
            near = r[e] if r[e] < r[a] else r[a]
            spacing = _pairwise_sum(gap, a, last + 1 - a)
            threshold = step_abs
            if step_rel * near > threshold:
                threshold = step_rel * near
            threshold = threshold + step_spacing * near * spacing
            keep = not (abs(r[e] - r[a]) <= threshold)
        elif not (ret[a] or ret[e]):
            keep = False
        if keep:
            merged[a] = e
        i = j + 1
    k = 0
    for i in range(m1):
        if step[i] and not drop[i]:
            left[k] = i
            right[k] = i + 1
            k += 1
        elif merged[i] >= 0:
            left[k] = i
            right[k] = merged[i]
            k += 1
    return k


@njit(cache=True, error_model="numpy")
def _long_runs(
    starts: NDArray[np.bool_],
    ends: NDArray[np.bool_],
    r: NDArray[np.float64],
    ret: NDArray[np.bool_],
    split_abs: float,
    split_rel: float,
) -> tuple[
    NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.bool_]
]:  # pragma: no cover
    """The runs of more than two beams: their first and last beams, the tolerance of their
    farthest beam (OpenCV splits the run with it), and whether the nearest beam's tolerance is
    below ``_REFINE`` times that (the run is then refined beam by beam)."""
    n = r.shape[0]
    run_start = starts.nonzero()[0]
    run_end = ends.nonzero()[0]
    runs = run_start.shape[0]
    first = np.empty(runs, np.intp)
    last = np.empty(runs, np.intp)
    eps_run = np.empty(runs)
    deep = np.empty(runs, np.bool_)
    count = 0
    for k in range(runs):
        if run_end[k] - run_start[k] > 1:
            # Over the beams up to the next run's start, as np.maximum.reduceat took them.
            stop = run_start[k + 1] if k + 1 < runs else n
            farthest = r[run_start[k]] if ret[run_start[k]] else 0.0
            nearest = r[run_start[k]]
            for i in range(run_start[k] + 1, stop):
                farthest = _np_max(farthest, r[i] if ret[i] else 0.0)
                nearest = _np_min(nearest, r[i])
            first[count] = run_start[k]
            last[count] = run_end[k]
            eps_run[count] = split_abs + split_rel * farthest
            deep[count] = split_abs + split_rel * nearest < _REFINE * eps_run[count]
            count += 1
    return first[:count], last[:count], eps_run[:count], deep[:count]


@njit(cache=True, error_model="numpy")
def _split_pieces(
    starts: NDArray[np.bool_],
    ends: NDArray[np.bool_],
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    tol: NDArray[np.float64],
    first: NDArray[np.intp],
    last: NDArray[np.intp],
    deep: NDArray[np.bool_],
    inner: NDArray[np.float32],
    mid: NDArray[np.float64],
) -> NDArray[np.bool_]:  # pragma: no cover
    """Which beams end faces: every run's ends, the points OpenCV kept inside the long runs
    (``inner``, found by bearing), and, in the runs to refine, the split points of
    :func:`_split` between those.

    OpenCV's ``approxPolyDP`` first splits each run with the tolerance of its farthest beam,
    the largest of the run (every split it makes stands out of the noise anywhere in the run).
    In a run whose nearest beam's tolerance is below ``_REFINE`` times that (a wall seen
    obliquely, from near to four times as far), :func:`_split` goes on splitting the pieces
    with every beam's own tolerance, so that a near corner is not held to the far end's
    tolerance. (Refining every run measured no better on the paper loop, and cost a fifth of
    the encoding time.)
    """
    n = x.shape[0]
    breaks = starts | ends
    count = first.shape[0]
    pieces = np.zeros(n, np.bool_)
    for k in range(count):
        pieces[first[k]] = True
        pieces[last[k]] = True
    for i in range(inner.shape[0]):
        bearing = np.float64(math.atan2(inner[i, 1], inner[i, 0]))
        pieces[np.searchsorted(mid, bearing)] = True
    breaks |= pieces
    any_deep = False
    for k in range(count):
        any_deep = any_deep or deep[k]
    if not any_deep:
        return breaks
    # The pieces between consecutive marks: sorted when OpenCV kept an inner point, and
    # otherwise (as the array version took them) the runs' first beams, then their last ones.
    order = pieces.nonzero()[0] if inner.shape[0] else np.concatenate((first, last))
    stack = np.empty(2 * n + 8, np.intp)
    for j in range(order.shape[0] - 1):
        a = order[j]
        e = order[j + 1]
        run = np.searchsorted(last, a)
        run_c = min(run, count - 1)
        if run < count and e <= last[run_c] and deep[run_c] and e - a > 1:
            _split(a, e, x, y, tol, breaks, stack)
    return breaks


@njit(cache=True, error_model="numpy")
def _split(
    a: int,
    e: int,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    tol: NDArray[np.float64],
    breaks: NDArray[np.bool_],
    stack: NDArray[np.intp],
) -> None:  # pragma: no cover
    """Recursive line splitting of the chord ``a .. e``: a chord splits at its interior beam
    farthest from it relative to that beam's tolerance (the first of equals), when that beam
    is farther than its tolerance. Marks the split points in ``breaks``."""
    stack[0] = a
    stack[1] = e
    top = 1
    while top > 0:
        top -= 1
        a = stack[2 * top]
        e = stack[2 * top + 1]
        ax = x[a]
        ay = y[a]
        ux = x[e] - ax
        uy = y[e] - ay
        length = math.sqrt(ux * ux + uy * uy)
        inv = 1.0 / (length if length > 0 else 1.0)
        cux = ux * inv
        cuy = uy * inv
        best = -1
        best_dev = 0.0
        for p in range(a + 1, e):
            dev = abs(cux * (y[p] - ay) - cuy * (x[p] - ax)) / tol[p]
            if best < 0 or dev > best_dev or (best_dev != best_dev and dev == dev):
                best = p
                best_dev = dev
        if best_dev > 1.0:
            breaks[best] = True
            if best - a > 1:
                stack[2 * top] = a
                stack[2 * top + 1] = best
                top += 1
            if e - best > 1:
                stack[2 * top] = best
                stack[2 * top + 1] = e
                top += 1


@njit(cache=True, error_model="numpy")
def _faces(
    breaks: NDArray[np.bool_],
    starts: NDArray[np.bool_],
    ends: NDArray[np.bool_],
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    tol: NDArray[np.float64],
    prm: NDArray[np.float64],
) -> tuple[
    NDArray[np.intp],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
]:  # pragma: no cover
    """Fit a line to every face, merge faces that do not make a vertex, find the vertices.

    Args:
        breaks: which beams end faces (run ends included); changed in place.
        starts: which beams start a run.
        ends: which beams end a run.
        x: the beams' points, robot frame.
        y: the beams' points, robot frame.
        tol: the line-splitting tolerance of every beam.
        prm: the options (see ``_STEP_ABS`` ...).

    Returns:
        The vertices' beams, their turns and points ``(vx, vy)``, and the lengths of the faces
        ending and starting at each beam.
    """
    n = x.shape[0]
    cos_turn_min = prm[_COS_TURN_MIN]
    min_face = prm[_MIN_FACE]
    gain = prm[_SHORT_GAIN]
    # Prefix sums of 1, x, y, x x, x y, y y over the beams, from 0 (np.cumsum's order).
    sums = np.zeros((6, n + 1))
    for i in range(n):
        sums[0, i + 1] = sums[0, i] + 1.0
        sums[1, i + 1] = sums[1, i] + x[i]
        sums[2, i + 1] = sums[2, i] + y[i]
        sums[3, i + 1] = sums[3, i] + x[i] * x[i]
        sums[4, i + 1] = sums[4, i] + x[i] * y[i]
        sums[5, i + 1] = sums[5, i] + y[i] * y[i]
    marks = breaks.nonzero()[0]
    fa = np.empty(n, np.intp)
    fe = np.empty(n, np.intp)
    cx = np.empty(n)
    cy = np.empty(n)
    ux = np.empty(n)
    uy = np.empty(n)
    lf = np.empty(n, np.intp)
    cross = np.empty(n)
    dot = np.empty(n)
    score = np.empty(n)
    remove = np.empty(n, np.bool_)
    short_right = np.empty(n, np.bool_)
    joints = 0
    faces = 0
    settled = False
    for _ in range(_MAX_MERGE_ROUNDS):
        # A face joins consecutive breaks, unless the first one ends a run.
        faces = 0
        for j in range(marks.shape[0] - 1):
            if not ends[marks[j]]:
                fa[faces] = marks[j]
                fe[faces] = marks[j + 1]
                faces += 1
        joints = 0
        for f in range(faces - 1):
            if fe[f] == fa[f + 1]:
                lf[joints] = f
                joints += 1
        if joints == 0:
            break
        # Fit each face without the beams it shares with a neighbouring face (the corner lies
        # between them and either may be on the other face), when it has beams to spare: the
        # total-least-squares line, oriented in scan order.
        for f in range(faces):
            a = fa[f]
            e = fe[f]
            if e - a >= 4:
                a += 0 if starts[a] else 1
                e -= 0 if ends[e] else 1
            m0 = sums[0, e + 1] - sums[0, a]
            m1 = sums[1, e + 1] - sums[1, a]
            m2 = sums[2, e + 1] - sums[2, a]
            cx[f] = m1 / m0
            cy[f] = m2 / m0
            sxx = (sums[3, e + 1] - sums[3, a]) - cx[f] * m1
            sxy = (sums[4, e + 1] - sums[4, a]) - cx[f] * m2
            syy = (sums[5, e + 1] - sums[5, a]) - cy[f] * m2
            theta = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
            ux[f] = math.cos(theta)
            uy[f] = math.sin(theta)
            if cx[f] * uy[f] - cy[f] * ux[f] < 0:  # counter-clockwise about the robot
                ux[f] = -ux[f]
                uy[f] = -uy[f]
        any_remove = False
        for q in range(joints):
            lq = lf[q]
            rq = lq + 1
            cross[q] = ux[lq] * uy[rq] - uy[lq] * ux[rq]
            dot[q] = ux[lq] * ux[rq] + uy[lq] * uy[rq]
            v = fe[lq]
            pa = fa[lq]
            pe = fe[rq]
            # A vertex must turn the boundary by angle_min_deg, and still stand out of the
            # chord of its final neighbours as line splitting required of the larger chord.
            qx = x[pe] - x[pa]
            qy = y[pe] - y[pa]
            chord = math.sqrt(qx * qx + qy * qy) * tol[v]
            score[q] = abs(qx * (y[v] - y[pa]) - qy * (x[v] - x[pa])) / (
                chord if chord > 0 else 1.0
            )
            gone = dot[q] > cos_turn_min or score[q] <= 1.0
            short_left = v - pa < min_face
            short_r = pe - v < min_face
            if gain > 0:
                # A one-interval face at a run end counts when its far beam lies clearly off
                # the other face's line.
                off_left = abs(ux[rq] * (y[pa] - cy[rq]) - uy[rq] * (x[pa] - cx[rq]))
                off_right = abs(ux[lq] * (y[pe] - cy[lq]) - uy[lq] * (x[pe] - cx[lq]))
                short_left = short_left and not (starts[pa] and off_left > gain * tol[pa])
                short_r = short_r and not (ends[pe] and off_right > gain * tol[pe])
            remove[q] = gone or (short_left and starts[pa]) or (short_r and ends[pe])
            short_right[q] = short_r
        # A short face between two vertices: the corner lies between two beams and line
        # splitting marked both. Keep the one standing out more; dropping both would lose the
        # corner (docs/encoder.md).
        for q in range(joints - 1):
            if short_right[q] and lf[q] + 1 == lf[q + 1]:
                remove[q if score[q] < score[q + 1] else q + 1] = True
        for q in range(joints):
            any_remove = any_remove or remove[q]
        # Remove only the weakest of neighbouring candidates in one round: the others' chords
        # change when it goes.
        if any_remove and joints > 1:
            spared = np.zeros(joints, np.bool_)
            for q in range(joints - 1):
                if lf[q] + 1 == lf[q + 1]:
                    weak = score[q] if remove[q] else np.inf
                    weak_next = score[q + 1] if remove[q + 1] else np.inf
                    if weak_next < weak:
                        spared[q] = True
                    if weak <= weak_next:
                        spared[q + 1] = True
            any_remove = False
            for q in range(joints):
                remove[q] = remove[q] and not spared[q]
                any_remove = any_remove or remove[q]
        if not any_remove:
            settled = True
            break
        for q in range(joints):
            if remove[q]:
                breaks[fe[lf[q]]] = False
        marks = breaks.nonzero()[0]
    ending = np.zeros(n)
    starting = np.zeros(n)
    for f in range(faces):
        dx = x[fe[f]] - x[fa[f]]
        dy = y[fe[f]] - y[fa[f]]
        length = math.sqrt(dx * dx + dy * dy)
        ending[fe[f]] = length
        starting[fa[f]] = length
    if not settled:
        joints = 0  # no joint, or the rounds did not settle (they always do well before)
    vertex = np.empty(joints, np.intp)
    turn = np.empty(joints)
    vx = np.empty(joints)
    vy = np.empty(joints)
    for q in range(joints):
        lq = lf[q]
        rq = lq + 1
        vertex[q] = fe[lq]
        turn[q] = math.atan2(cross[q], dot[q])
        # Where the left face's line crosses the right one's (the midpoint where they are
        # parallel, which a vertex's minimum turn rules out).
        denom = ux[lq] * uy[rq] - uy[lq] * ux[rq]
        parallel = abs(denom) < 1e-12
        s = ((cx[rq] - cx[lq]) * uy[rq] - (cy[rq] - cy[lq]) * ux[rq]) / (1.0 if parallel else denom)
        if parallel:
            s = 0.0
        vx[q] = cx[lq] + s * ux[lq]
        vy[q] = cy[lq] + s * uy[lq]
    return vertex, turn, vx, vy, ending, starting


def _code(
    symbols: str,
    rows: NDArray[np.float64],
    fov: float,
    max_range: float,
    compass: float | None,
    outline: NDArray[np.float32] | None = None,
) -> Code:
    return Code(symbols, rows.astype(np.float32), fov, max_range, compass, outline)


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the default view encoder ``singular-points``."""
    registry.add(
        "singular-points",
        SingularPoints,
        options=SingularPointsOptions,
        summary="steps and polygon vertices of the range image, with descriptors",
        capabilities=("deterministic",),
    )


__all__ = [
    "COLUMNS",
    "FAR",
    "LEFT_LEN",
    "NEAR",
    "RIGHT_LEN",
    "VERTEX_ANGLE",
    "SingularPoints",
    "SingularPointsOptions",
]
