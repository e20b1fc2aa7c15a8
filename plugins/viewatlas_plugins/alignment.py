"""Egocentric alignment of two views' outlines: 2D point-to-point ICP, compiled with numba.

Two plugins use it: the inverse memory ``scan-match`` (the command between two views, TR) and
the heavy-change test ``overlap`` (what share of each view the other explains). Both compare
views, never poses: the result is where the robot of view ``b`` stands as seen from view ``a``.

**The fit.** ``b``'s points are moved by a rigid transform (turn ``theta``, then displacement
``(dx, dy)``: ``p -> R(theta) p + t``) onto ``a``'s. Each iteration pairs every moved point
with its nearest point of ``a`` (brute force: a few dozen points each), keeps the pairs within
the gate, and solves the 2D rigid fit in closed form (Kabsch: ``theta = atan2(sum of cross
products, sum of dot products)`` of the centred pairs). The gate starts at eight times the
inlier tolerance and halves each iteration down to it. A point at range ``r`` is an inlier
within ``tolerance + range_fraction * r``: beams spread apart with range.

**Starts.** The first start of a grid is refined first and kept if it explains
:data:`EARLY_ACCEPT` of ``b``. Otherwise every start runs :data:`COARSE_ITERATIONS` on every
fourth point of ``b``, and the one with the most inliers is refined with all points.

**Why numba.** An ICP iteration is a handful of small array operations. In numpy, with about
12 calls an iteration on 64 x 64 points, one alignment cost 0.9 to 1.9 ms on the development
machine, so the per-step path (THC and TR each align once or more) ran at well under 1000
scans a second. The same loop compiled by numba costs 0.1 to 0.3 ms with a grid of starts,
and one ICP of 96 x 96 points well under 0.1 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from viewatlas.core.contracts import Code, Command
from viewatlas.core.geometry import wrap_angle

COARSE_ITERATIONS = 4
"""ICP iterations every start of the grid gets before the best one is refined."""

EARLY_ACCEPT = 0.9
"""The first start of a grid (no motion) is refined first, and kept without trying the others
when it brings this share of ``b``'s points within tolerance: views a small motion apart, the
common case on the per-step path, cost one ICP instead of a grid."""


Masks = tuple[NDArray[np.bool_], NDArray[np.bool_]]
"""A mask of an outline's points that the other explains, and one of those it can see."""


@dataclass(frozen=True, slots=True)
class Alignment:
    """The best rigid fit of view ``b``'s outline onto view ``a``'s.

    Attributes:
        dx: where ``b``'s robot stands in ``a``'s frame, ahead ...
        dy: ... and to the left (the views' units) ...
        dtheta: ... and turned by (radians, in ``[-pi, pi)``).
        overlap: the share of ``b``'s points within tolerance of ``a``'s under the fit, among
            those that fall inside ``a``'s field of view.
        overlap_back: the share of ``a``'s points within tolerance of ``b``'s (the fit
            inverted), among those inside ``b``'s field of view.
        inliers: how many of ``b``'s points are within tolerance.
        rms: the RMS distance of those inliers.
        masks: what :func:`explained` says of the fit: ``((explained_a, seen_a),
            (explained_b, seen_b))``.
    """

    dx: float
    dy: float
    dtheta: float
    overlap: float
    overlap_back: float
    inliers: int
    rms: float
    masks: tuple[Masks, Masks] | None = field(default=None, repr=False, compare=False)

    @property
    def command(self) -> Command:
        """The paper's command: turn by ``dtheta``, then move along the new heading."""
        c, s = math.cos(self.dtheta), math.sin(self.dtheta)
        return Command(self.dtheta, self.dx * c + self.dy * s)

    @property
    def sideways(self) -> float:
        """The displacement across the new heading (what one command cannot do)."""
        c, s = math.cos(self.dtheta), math.sin(self.dtheta)
        return -self.dx * s + self.dy * c

    @property
    def mutual_overlap(self) -> float:
        """The smaller of the two overlaps: how much of both views the other explains."""
        return min(self.overlap, self.overlap_back)


def outline(code: Code) -> NDArray[np.float64] | None:
    """The code's outline as a C-contiguous ``(m, 2)`` float64 array, or ``None``."""
    if code.outline is None:
        return None
    return np.ascontiguousarray(code.outline, dtype=np.float64)


@njit(cache=True, nogil=True)
def _nearest(  # pragma: no cover - compiled
    a: NDArray[np.float64], qx: float, qy: float
) -> tuple[float, int]:
    """The squared distance to, and the index of, the point of ``a`` nearest to ``q``: brute
    force, which at a few hundred points beats any index."""
    best = 1e300
    bi = 0
    for i in range(a.shape[0]):
        ddx = a[i, 0] - qx
        ddy = a[i, 1] - qy
        d = ddx * ddx + ddy * ddy
        if d < best:
            best = d
            bi = i
    return best, bi


@njit(cache=True, nogil=True)
def _icp(  # pragma: no cover - compiled; tested through align()
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    stride: int,
    theta: float,
    tx: float,
    ty: float,
    iterations: int,
    tolerance: float,
    range_fraction: float,
) -> tuple[float, float, float, float, float]:
    """ICP of ``b[::stride]`` onto ``a`` from one start; returns the transform, the inlier
    count and the sum of squared inlier distances under the final transform."""
    m = b.shape[0]
    count = 0.0
    sumsq = 0.0
    for it in range(iterations + 1):
        scale = max(1.0, 8.0 / 2.0**it)
        c = math.cos(theta)
        s = math.sin(theta)
        w = 0.0
        sbx = sby = sax = say = 0.0
        sdot = scross = 0.0
        count = 0.0
        sumsq = 0.0
        for j in range(0, m, stride):
            px = b[j, 0]
            py = b[j, 1]
            qx = c * px - s * py + tx
            qy = s * px + c * py + ty
            tol = tolerance + range_fraction * math.sqrt(px * px + py * py)
            gate = tol * scale
            best, bi = _nearest(a, qx, qy)
            if best <= tol * tol:
                count += 1.0
                sumsq += best
            if best <= gate * gate:
                ax = a[bi, 0]
                ay = a[bi, 1]
                w += 1.0
                sbx += px
                sby += py
                sax += ax
                say += ay
                sdot += px * ax + py * ay
                scross += px * ay - py * ax
        if it == iterations or w < 3.0:
            break
        # centred sums: sum((pb - cb) . (pa - ca)) = sum(pb . pa) - w cb . ca
        cbx, cby, cax, cay = sbx / w, sby / w, sax / w, say / w
        dot = sdot - w * (cbx * cax + cby * cay)
        cross = scross - w * (cbx * cay - cby * cax)
        theta = math.atan2(cross, dot)
        c = math.cos(theta)
        s = math.sin(theta)
        tx = cax - (c * cbx - s * cby)
        ty = cay - (s * cbx + c * cby)
    return theta, tx, ty, count, sumsq


@njit(cache=True, nogil=True)
def _explained_mask(  # pragma: no cover - compiled; tested through explained()
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    theta: float,
    tx: float,
    ty: float,
    tolerance: float,
    range_fraction: float,
    half_fov: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per point of ``a``: whether it lies within tolerance of ``b`` moved by the transform,
    and whether it lies inside ``b``'s field of view (``|bearing| <= half_fov`` in ``b``'s
    frame, the transform inverted)."""
    c = math.cos(theta)
    s = math.sin(theta)
    n = a.shape[0]
    m = b.shape[0]
    moved = np.empty((m, 2))
    for j in range(m):
        moved[j, 0] = c * b[j, 0] - s * b[j, 1] + tx
        moved[j, 1] = s * b[j, 0] + c * b[j, 1] + ty
    near = np.zeros(n, dtype=np.bool_)
    seen = np.ones(n, dtype=np.bool_)
    full = half_fov >= math.pi - 1e-9
    for i in range(n):
        tol = tolerance + range_fraction * math.sqrt(a[i, 0] ** 2 + a[i, 1] ** 2)
        best, _ = _nearest(moved, a[i, 0], a[i, 1])
        near[i] = best <= tol * tol
        if not full:
            # a's point in b's frame: R(-theta) (p - t)
            px = a[i, 0] - tx
            py = a[i, 1] - ty
            seen[i] = abs(math.atan2(-s * px + c * py, c * px + s * py)) <= half_fov
    return near, seen


@njit(cache=True, nogil=True)
def _align(  # pragma: no cover - compiled; tested through align()
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    starts: NDArray[np.float64],
    coarse: int,
    iterations: int,
    tolerance: float,
    range_fraction: float,
) -> tuple[float, float, float, float, float]:
    k = starts.shape[0]
    theta, tx, ty = starts[0, 0], starts[0, 1], starts[0, 2]
    if k > 1:
        # the first start refined; kept at once when it already explains most of b
        fit = _icp(a, b, 1, theta, tx, ty, iterations, tolerance, range_fraction)
        if fit[3] >= EARLY_ACCEPT * b.shape[0]:
            return fit
        best = -1.0
        for i in range(k):
            th, x, y, count, _ = _icp(
                a,
                b,
                4,
                starts[i, 0],
                starts[i, 1],
                starts[i, 2],
                coarse,
                tolerance,
                range_fraction,
            )
            if count > best:
                best = count
                theta, tx, ty = th, x, y
    return _icp(a, b, 1, theta, tx, ty, iterations, tolerance, range_fraction)


def start_grid(
    max_turn: float, max_move: float, turn_step: float, moves: int
) -> NDArray[np.float64]:
    """Starting transforms ``(theta, dx, dy)``: no motion first, then turns across
    ``[-max_turn, max_turn]`` at most ``turn_step`` apart, times ``moves`` moves ahead from 0
    up to below ``max_move``."""
    half = math.ceil(max_turn / turn_step) if turn_step > 0 else 0
    turns = np.linspace(-max_turn, max_turn, 2 * half + 1) if half else np.zeros(1)
    ahead = np.linspace(0.0, max_move, moves + 1)[:-1]
    grid_t, grid_d = np.meshgrid(turns, ahead, indexing="ij")
    t, d = grid_t.ravel(), grid_d.ravel()
    first = np.argmin(np.abs(t) + d)  # no motion (the grid always holds it)
    order = np.r_[first, np.delete(np.arange(len(t)), first)]
    t, d = t[order], d[order]
    return np.ascontiguousarray(np.column_stack([t, d * np.cos(t), d * np.sin(t)]))


def align(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    starts: NDArray[np.float64],
    iterations: int,
    tolerance: float,
    range_fraction: float,
    fov: float = 2.0 * math.pi,
) -> Alignment:
    """Align the points ``b`` onto the points ``a`` (both ``(n, 2)`` float64, C order).

    Args:
        a: the target outline.
        b: the outline to move.
        starts: ``(k, 3)`` starting transforms ``theta, dx, dy``; with more than one, each runs
            :data:`COARSE_ITERATIONS` on a quarter of ``b`` and the best is refined.
        iterations: ICP iterations of the refinement.
        tolerance: the inlier distance at range 0 ...
        range_fraction: ... plus this fraction of the point's range.
        fov: the views' field of view (radians, centred on the heading): a point that falls
            outside the other view's field of view under the fit counts for neither overlap.

    Returns:
        The fit, with both overlaps.
    """
    theta, tx, ty, count, sumsq = _align(
        a, b, starts, COARSE_ITERATIONS, iterations, tolerance, range_fraction
    )
    theta = wrap_angle(theta)
    masks = explained(a, b, float(theta), float(tx), float(ty), tolerance, range_fraction, fov)
    (in_a, seen_a), (in_b, seen_b) = masks
    return Alignment(
        float(tx),
        float(ty),
        float(theta),
        float((in_b & seen_b).sum()) / max(1, int(seen_b.sum())),
        float((in_a & seen_a).sum()) / max(1, int(seen_a.sum())),
        int(count),
        math.sqrt(sumsq / count) if count else math.inf,
        masks,
    )


def explained(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    theta: float,
    dx: float,
    dy: float,
    tolerance: float,
    range_fraction: float,
    fov: float = 2.0 * math.pi,
) -> tuple[Masks, Masks]:
    """Which points of each outline the other explains when ``b`` is moved onto ``a`` by the
    transform ``(theta, dx, dy)``, and which fall inside the other's field of view ``fov``:
    ``((explained_a, seen_a), (explained_b, seen_b))``, masks over ``a``'s and ``b``'s
    points."""
    c, s = math.cos(theta), math.sin(theta)
    back = (-theta, -(c * dx + s * dy), -(-s * dx + c * dy))  # the transform inverted
    half = 0.5 * fov
    in_a, seen_a = _explained_mask(a, b, theta, dx, dy, tolerance, range_fraction, half)
    in_b, seen_b = _explained_mask(b, a, *back, tolerance, range_fraction, half)
    return (in_a, seen_a), (in_b, seen_b)


__all__ = ["COARSE_ITERATIONS", "Alignment", "align", "explained", "outline", "start_grid"]
