"""The array version of ``singular-points`` before its kernel was compiled with numba: about
200 small numpy calls a view. Kept only as the reference the compiled encoder must match code
for code, bit for bit (``tests/unit/plugins/test_singular_points_kernel.py``).

Its options and descriptor columns are the plugin's own; only the encoding is kept here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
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
from viewatlas_plugins.singular_points import (
    COLUMNS,
    FAR,
    LEFT_LEN,
    NEAR,
    RIGHT_LEN,
    VERTEX_ANGLE,
    SingularPointsOptions,
)

_WHERE = "view_encoder 'singular-points'"
_STEP_CHARS = np.array([STEP_DOWN, STEP_UP])
_ANGLE_CHARS = np.array([ANGLE_OUTWARD, ANGLE_TOWARD])
_MAX_SPLIT_LEVELS = 64
_MAX_MERGE_ROUNDS = 8
_REFINE = 0.25
"""Runs whose range varies more than ``1 / _REFINE`` times are split beam by beam."""


class ReferenceSingularPoints:
    """The ``singular-points`` view encoder: steps and polygon vertices of a range image.

    Args:
        options: the encoder's options.
        context: the command limits and the encoder's generator (unused: encoding is
            deterministic).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    def __init__(self, options: SingularPointsOptions, context: ComponentContext) -> None:
        self.options = options
        self.context = context
        self._cos_turn_min = math.cos(math.radians(options.angle_min_deg))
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
        raw = np.asarray(view.ranges, dtype=np.float64)
        ret = raw < max_range  # inf and NaN compare False: no-returns
        if not ret.any():
            return _code("", np.empty((0, COLUMNS)), fov, max_range, view.compass, empty)
        r = np.where(ret, raw, max_range)
        x = r * beams.cos
        y = r * beams.sin
        outline = self._outline(x, y, ret)

        # -- steps between neighbouring beams ---------------------------------------------
        r0 = r[:-1]
        r1 = r[1:]
        both = ret[:-1] & ret[1:]
        near = np.minimum(r0, r1)
        threshold = np.maximum(o.step_abs, o.step_rel * near) + o.step_spacing * near * beams.gap
        jump = both & (np.abs(r1 - r0) > threshold)
        if jump.any():
            jump &= ~self._grazing(r, x, y, ret)
        step = jump | (ret[:-1] != ret[1:])
        # No step at the field of view's edges: a step needs two beams on each side.
        step[0] = step[-1] = False
        left = step.nonzero()[0]
        right = left + 1
        lone = step[:-1] & step[1:]
        if lone.any():
            left, right = self._merge_lone_beams(left, right, lone, r, ret, beams.gap)

        # -- runs of returns without a step, and their polygon faces ---------------------------
        inside = both & ~step  # pairs (i, i + 1) inside one run
        starts = np.ones(n, dtype=bool)
        starts[1:] = ~inside
        starts &= ret
        ends = np.ones(n, dtype=bool)
        ends[:-1] = ~inside
        ends &= ret
        tol = o.split_tol_abs + o.split_tol_rel * r
        breaks = self._split_runs(starts.nonzero()[0], ends.nonzero()[0], x, y, r, ret, tol, beams)
        faces = self._faces(breaks, starts, ends, x, y, tol)

        # -- assemble the symbols in scan order ----------------------------------------------
        k = left.size
        m = faces.vertices.size
        rows = np.empty((k + m, COLUMNS))
        chars = np.empty(k + m, dtype="<U1")
        if k:
            rl = r[left]
            rr = r[right]
            step_near = np.minimum(rl, rr)
            rows[:k, BEARING] = 0.5 * (bearings[left] + bearings[right])
            rows[:k, RANGE] = step_near
            rows[:k, NEAR] = step_near
            rows[:k, FAR] = np.maximum(rl, rr)
            rows[:k, VERTEX_ANGLE] = 0.0
            rows[:k, LEFT_LEN] = faces.ending[left]
            rows[:k, RIGHT_LEN] = faces.starting[right]
            chars[:k] = _STEP_CHARS[(rr > rl).view(np.int8)]
        if m:
            v = faces.vertices
            vb = np.arctan2(faces.vy, faces.vx)
            # The corner lies within half a beam of the beam that split the faces.
            np.clip(vb, beams.low[v], beams.high[v], out=vb)
            vr = np.sqrt(faces.vx * faces.vx + faces.vy * faces.vy)
            rows[k:, BEARING] = vb
            rows[k:, RANGE] = vr
            rows[k:, NEAR] = vr
            rows[k:, FAR] = vr
            rows[k:, VERTEX_ANGLE] = math.pi - np.abs(faces.turn)
            rows[k:, LEFT_LEN] = faces.ending[v]
            rows[k:, RIGHT_LEN] = faces.starting[v]
            chars[k:] = _ANGLE_CHARS[(faces.turn < 0).view(np.int8)]
            if k:
                order = np.argsort(np.concatenate((left + right, 2 * v)), kind="stable")
                rows = rows[order]
                chars = chars[order]
        return _code("".join(chars.tolist()), rows, fov, max_range, view.compass, outline)

    # -- steps ---------------------------------------------------------------------------------

    def _grazing(
        self,
        r: NDArray[np.float64],
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        ret: NDArray[np.bool_],
    ) -> NDArray[np.bool_]:
        """Which pairs (i, i + 1) lie on a wall seen at a grazing angle.

        Such a wall jumps by ``r * gap * tan(incidence)`` from beam to beam, which passes any
        step threshold near 90 degrees of incidence, but its points stay on one line. A pair
        is on a wall when four consecutive beams around it are collinear: its two beams and
        one more on each side, or its near beam and the three beams on the far side (the far
        surface continues back to the near point; the near side may be another object's
        edge, as in a staircase of steps behind it). Beam ``j`` is collinear with its two
        neighbours when each neighbour lies within ``graze_tol_abs + graze_tol_rel * r`` of
        the line through ``j`` and the other neighbour, beyond ``j``.
        """
        o = self.options
        n = r.shape[0]
        dx = x[1:] - x[:-1]
        dy = y[1:] - y[:-1]
        seg = np.sqrt(dx * dx + dy * dy)
        # Beam j (1 .. n - 2) continues the line of j - 1 and j + 1 when each neighbour lies
        # within its tolerance of the line through j and the other neighbour.
        cross = np.abs(dx[:-1] * dy[1:] - dy[:-1] * dx[1:])
        dot = dx[:-1] * dx[1:] + dy[:-1] * dy[1:]
        tol = o.graze_tol_abs + o.graze_tol_rel * r
        line = np.zeros(n + 2, dtype=bool)  # line[j + 1]: beam j on the line of j - 1, j + 1
        line[2:-2] = (
            (cross <= tol[2:] * seg[:-1])
            & (cross <= tol[:-2] * seg[1:])
            & (dot > 0)
            & ret[:-2]
            & ret[1:-1]
            & ret[2:]
        )
        # For the pair (i, i + 1): beams i - 1 .. i + 2 collinear is line[i] & line[i + 1].
        centre = line[1:-2] & line[2:-1]  # index i: line at beams i and i + 1
        centre = centre[: n - 1]
        # The near beam and three far beams: i .. i + 3 (near i) or i - 2 .. i + 1 (near i + 1).
        ahead = line[2:-1] & line[3:]  # beams i + 1 and i + 2
        behind = line[0:-3] & line[1:-2]  # beams i - 1 and i
        near_first = r[:-1] < r[1:]
        far_side = np.where(near_first, ahead[: n - 1], behind[: n - 1])
        result: NDArray[np.bool_] = centre | far_side
        return result

    def _merge_lone_beams(
        self,
        left: NDArray[np.intp],
        right: NDArray[np.intp],
        lone: NDArray[np.bool_],
        r: NDArray[np.float64],
        ret: NDArray[np.bool_],
        gap: NDArray[np.float64],
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Replace the two steps around a lone beam (a run of one beam) by at most one.

        A surface seen by a single beam between two steps (the tip of an object, a staircase
        of steps, a gap in a wall one beam wide, a noise spike) comes and goes from one view
        to the next. The beams on either side of a chain of such lone beams decide: one step
        between them when their ranges jump (``"D D"`` becomes ``"D"``), none when they do
        not (``"U D"`` around a one-beam gap, or ``"D U"`` around a one-beam pole, vanish).

        Returns:
            The steps' beams on their lower-bearing and higher-bearing sides.
        """
        o = self.options
        lone_beams = lone.nonzero()[0] + 1
        cut = (np.diff(lone_beams) > 1).nonzero()[0]
        firsts = lone_beams[np.concatenate(([0], cut + 1))]
        lasts = lone_beams[np.concatenate((cut, [lone_beams.size - 1]))]
        drop = np.zeros(r.shape[0], dtype=bool)
        extra_left: list[int] = []
        extra_right: list[int] = []
        for first, last in zip(firsts.tolist(), lasts.tolist(), strict=True):
            a = first - 1
            b = last + 1
            drop[a : last + 1] = True
            if ret[a] and ret[b]:
                near = min(r[a], r[b])
                spacing = float(gap[a : last + 1].sum())
                threshold = max(o.step_abs, o.step_rel * near) + o.step_spacing * near * spacing
                if abs(r[b] - r[a]) <= threshold:
                    continue
            elif not (ret[a] or ret[b]):
                continue
            extra_left.append(a)
            extra_right.append(b)
        keep = ~drop[left]
        left = np.concatenate((left[keep], np.array(extra_left, dtype=np.intp)))
        right = np.concatenate((right[keep], np.array(extra_right, dtype=np.intp)))
        order = np.argsort(left, kind="stable")
        return left[order], right[order]

    # -- angles --------------------------------------------------------------------------------

    def _split_runs(
        self,
        run_start: NDArray[np.intp],
        run_end: NDArray[np.intp],
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        r: NDArray[np.float64],
        ret: NDArray[np.bool_],
        tol: NDArray[np.float64],
        beams: _Beams,
    ) -> NDArray[np.intp]:
        """Recursive line splitting (Douglas-Peucker) of every run, with a tolerance that
        grows with range.

        OpenCV's ``approxPolyDP`` first splits each run with the tolerance of its farthest
        beam, the largest of the run (every split it makes stands out of the noise anywhere in
        the run). In a run whose nearest beam's tolerance is below ``_REFINE`` times that (a
        wall seen obliquely, from near to four times as far), :func:`_split` goes on
        splitting the pieces with every beam's own tolerance, so that a near corner is not
        held to the far end's tolerance. (Refining every run measured no better on the paper
        loop, and cost a fifth of the encoding time.)

        Returns:
            The sorted beam indices that end faces: every run's ends and the split points.
        """
        o = self.options
        long_runs = (run_end - run_start > 1).nonzero()[0]
        n = x.shape[0]
        if not long_runs.size:
            return _sorted_set(n, run_start, run_end)
        farthest = np.maximum.reduceat(np.where(ret, r, 0.0), run_start)[long_runs]
        eps_run = o.split_tol_abs + o.split_tol_rel * farthest
        eps = eps_run.tolist()
        points = np.empty((x.shape[0], 2), dtype=np.float32)
        points[:, 0] = x
        points[:, 1] = y
        first = run_start[long_runs]
        last = run_end[long_runs]
        kept_points: list[NDArray[np.float32]] = []
        for k, (a, e) in enumerate(zip(first.tolist(), last.tolist(), strict=True)):
            kept = np.asarray(cv2.approxPolyDP(points[a : e + 1], eps[k], False), np.float32)
            if kept.shape[0] > 2:
                kept_points.append(kept.reshape(-1, 2)[1:-1])
        pieces = np.concatenate((first, last))
        if kept_points:
            inner = np.concatenate(kept_points)
            at = np.searchsorted(beams.mid, np.arctan2(inner[:, 1], inner[:, 0]))
            pieces = _sorted_set(n, pieces, at)
        nearest = np.minimum.reduceat(r, run_start)[long_runs]
        deep = o.split_tol_abs + o.split_tol_rel * nearest < _REFINE * eps_run
        if not deep.any():
            return _sorted_set(n, run_start, run_end, pieces)
        a = pieces[:-1]
        e = pieces[1:]
        run = np.searchsorted(last, a, side="left")
        run_c = np.minimum(run, last.size - 1)
        within = (run < last.size) & (e <= last[run_c]) & deep[run_c]
        more = _split(a[within], e[within], x, y, tol)
        return _sorted_set(n, run_start, run_end, pieces, more)

    def _faces(
        self,
        breaks: NDArray[np.intp],
        starts: NDArray[np.bool_],
        ends: NDArray[np.bool_],
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        tol: NDArray[np.float64],
    ) -> _Faces:
        """Fit a line to every face, merge faces that do not make a vertex, find the vertices.

        Args:
            breaks: the sorted face ends from :func:`_split` (run ends included).
            starts: which beams start a run.
            ends: which beams end a run.
            x: the beams' points, robot frame.
            y: the beams' points, robot frame.
            tol: the line-splitting tolerance of every beam.

        Returns:
            The faces and the vertices between them.
        """
        o = self.options
        n = x.shape[0]
        sums = _moments(x, y)
        empty_i = np.empty(0, dtype=np.intp)
        empty_f = np.empty(0)
        v = empty_i
        turn = vx = vy = empty_f
        for _ in range(_MAX_MERGE_ROUNDS):
            # A face joins consecutive breaks, unless the first one ends a run.
            a = breaks[:-1]
            e = breaks[1:]
            face = ~ends[a]
            a = a[face]
            e = e[face]
            joint = (e[:-1] == a[1:]).nonzero()[0]  # the face left of each vertex
            if not joint.size:
                v = empty_i
                turn = vx = vy = empty_f
                break
            # Fit each face without the beams it shares with a neighbouring face (the corner
            # lies between them and either may be on the other face), when it has beams to
            # spare.
            spare = e - a >= 4
            cx, cy, ux, uy = _fit_lines(sums, a + (spare & ~starts[a]), e - (spare & ~ends[e]))
            lf = joint
            rf = joint + 1
            cross = ux[lf] * uy[rf] - uy[lf] * ux[rf]
            dot = ux[lf] * ux[rf] + uy[lf] * uy[rf]
            v = e[lf]
            pa = a[lf]
            pe = e[rf]
            # A vertex must turn the boundary by angle_min_deg, and still stand out of the
            # chord of its final neighbours as line splitting required of the larger chord.
            qx = x[pe] - x[pa]
            qy = y[pe] - y[pa]
            chord = np.sqrt(qx * qx + qy * qy) * tol[v]
            score = np.abs(qx * (y[v] - y[pa]) - qy * (x[v] - x[pa]))
            score /= np.where(chord > 0, chord, 1.0)
            remove = (dot > self._cos_turn_min) | (score <= 1.0)
            n_left = v - pa
            n_right = pe - v
            short_left = n_left < o.min_face_beams
            short_right = n_right < o.min_face_beams
            at_start = starts[pa]
            at_end = ends[pe]
            if o.short_face_gain > 0 and (short_left.any() or short_right.any()):
                # A one-interval face at a run end counts when its far beam lies clearly off
                # the other face's line.
                gain = o.short_face_gain
                off_left = np.abs(ux[rf] * (y[pa] - cy[rf]) - uy[rf] * (x[pa] - cx[rf]))
                off_right = np.abs(ux[lf] * (y[pe] - cy[lf]) - uy[lf] * (x[pe] - cx[lf]))
                short_left &= ~(at_start & (off_left > gain * tol[pa]))
                short_right &= ~(at_end & (off_right > gain * tol[pe]))
            remove |= (short_left & at_start) | (short_right & at_end)
            # A short face between two vertices: the corner lies between two beams and line
            # splitting marked both. Keep the one standing out more; dropping both would
            # lose the corner (docs/encoder.md).
            pair = (short_right[:-1] & (rf[:-1] == lf[1:])).nonzero()[0]
            if pair.size:
                remove[np.where(score[pair] < score[pair + 1], pair, pair + 1)] = True
            # Remove only the weakest of neighbouring candidates in one round: the others'
            # chords change when it goes.
            if remove.any() and rf.size > 1:
                adjacent = rf[:-1] == lf[1:]
                weak = np.where(remove, score, np.inf)
                spared = np.zeros(remove.size, dtype=bool)
                spared[:-1] = adjacent & (weak[1:] < weak[:-1])
                spared[1:] |= adjacent & (weak[:-1] <= weak[1:])
                remove &= ~spared
            if not remove.any():
                turn = np.arctan2(cross, dot)
                vx, vy = _intersect(cx[lf], cy[lf], ux[lf], uy[lf], cx[rf], cy[rf], ux[rf], uy[rf])
                break
            drop = np.zeros(n, dtype=bool)
            drop[v[remove]] = True
            breaks = breaks[~drop[breaks]]
        else:  # pragma: no cover - the rounds always settle well before the limit
            v = empty_i
            turn = vx = vy = empty_f
        dx = x[e] - x[a]
        dy = y[e] - y[a]
        length = np.sqrt(dx * dx + dy * dy)
        ending = np.zeros(n)
        ending[e] = length
        starting = np.zeros(n)
        starting[a] = length
        return _Faces(v, turn, vx, vy, ending, starting)


@dataclass(frozen=True, slots=True)
class _Faces:
    """The vertices of a view, and the lengths of the faces ending and starting at each beam."""

    vertices: NDArray[np.intp]
    turn: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    ending: NDArray[np.float64]
    starting: NDArray[np.float64]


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


def _split(
    seg_a: NDArray[np.intp],
    seg_e: NDArray[np.intp],
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    tol: NDArray[np.float64],
) -> NDArray[np.intp]:
    """Recursive line splitting of the chords ``seg_a[k] .. seg_e[k]`` at once, one level of
    the recursion a pass.

    A chord splits at its interior beam farthest from it relative to that beam's tolerance,
    when that beam is farther than its tolerance.

    Returns:
        The split points (beam indices), unsorted.
    """
    found = [np.empty(0, dtype=np.intp)]
    keep = seg_e - seg_a > 1
    seg_a = seg_a[keep]
    seg_e = seg_e[keep]
    while seg_a.size:
        inner = seg_e - seg_a - 1
        first = np.cumsum(inner) - inner
        count = int(first[-1] + inner[-1])
        ax = x[seg_a]
        ay = y[seg_a]
        ux = x[seg_e] - ax
        uy = y[seg_e] - ay
        length = np.sqrt(ux * ux + uy * uy)
        inv = 1.0 / np.where(length > 0, length, 1.0)
        # Per beam: the chord it belongs to, as (ax, ay, ux / length, uy / length, offset).
        chords = np.repeat(np.stack((ax, ay, ux * inv, uy * inv, seg_a + 1 - first)), inner, axis=1)
        pos = np.arange(count) + chords[4].astype(np.intp)
        dev = np.abs(chords[2] * (y[pos] - chords[1]) - chords[3] * (x[pos] - chords[0]))
        dev /= tol[pos]
        seg = np.repeat(np.arange(seg_a.size), inner)
        best = np.lexsort((-dev, seg))[first]
        split = dev[best] > 1.0
        if not split.any():
            break
        at = pos[best[split]]
        found.append(at)
        seg_a, seg_e = seg_a[split], seg_e[split]
        left = at - seg_a > 1
        right = seg_e - at > 1
        seg_a, seg_e = (
            np.concatenate((seg_a[left], at[right])),
            np.concatenate((at[left], seg_e[right])),
        )
    return np.concatenate(found)


def _sorted_set(n: int, *indices: NDArray[np.intp]) -> NDArray[np.intp]:
    """The distinct beam indices (below ``n``) of ``indices``, sorted."""
    mark = np.zeros(n, dtype=bool)
    for index in indices:
        mark[index] = True
    result: NDArray[np.intp] = mark.nonzero()[0]
    return result


def _moments(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Prefix sums of 1, x, y, x x, x y, y y over the beams (a leading column of zeros)."""
    n = x.shape[0]
    terms = np.empty((6, n + 1))
    terms[:, 0] = 0.0
    terms[0, 1:] = 1.0
    terms[1, 1:] = x
    terms[2, 1:] = y
    terms[3, 1:] = x * x
    terms[4, 1:] = x * y
    terms[5, 1:] = y * y
    result: NDArray[np.float64] = np.cumsum(terms, axis=1)
    return result


def _fit_lines(
    sums: NDArray[np.float64], a: NDArray[np.intp], e: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The total-least-squares line of beams ``a[k] .. e[k]`` of every face ``k``.

    Args:
        sums: the prefix sums of :func:`_moments`.
        a: the first beam of every face.
        e: the last beam of every face.

    Returns:
        The centroid ``(cx, cy)`` and the unit direction ``(ux, uy)``, oriented in scan order
        (from beam ``a`` toward beam ``e``).
    """
    m = sums[:, e + 1] - sums[:, a]
    count = m[0]
    cx = m[1] / count
    cy = m[2] / count
    sxx = m[3] - cx * m[1]
    sxy = m[4] - cx * m[2]
    syy = m[5] - cy * m[2]
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    ux = np.cos(theta)
    uy = np.sin(theta)
    # Orient along the scan: counter-clockwise about the robot, as bearings increase.
    flip = cx * uy - cy * ux < 0
    ux[flip] = -ux[flip]
    uy[flip] = -uy[flip]
    return cx, cy, ux, uy


def _intersect(
    ax: NDArray[np.float64],
    ay: NDArray[np.float64],
    aux: NDArray[np.float64],
    auy: NDArray[np.float64],
    bx: NDArray[np.float64],
    by: NDArray[np.float64],
    bux: NDArray[np.float64],
    buy: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where line ``a`` (point, unit direction) crosses line ``b`` (the midpoint of their
    points where they are parallel, which a vertex's minimum turn rules out)."""
    denom = aux * buy - auy * bux
    parallel = np.abs(denom) < 1e-12
    s = ((bx - ax) * buy - (by - ay) * bux) / np.where(parallel, 1.0, denom)
    s[parallel] = 0.0
    return ax + s * aux, ay + s * auy


def _code(
    symbols: str,
    rows: NDArray[np.float64],
    fov: float,
    max_range: float,
    compass: float | None,
    outline: NDArray[np.float32] | None = None,
) -> Code:
    return Code(symbols, rows.astype(np.float32), fov, max_range, compass, outline)
