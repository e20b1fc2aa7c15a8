"""Plane geometry, in one place: angles, rigid motions of SE(2), the same-place test and
polygons.

Everything here is arithmetic on numbers and arrays; nothing knows where the robot is. The
learner uses the angle wrapping and the composition of motions (a command followed by
another); the world and the evaluator use them on poses, with the same-place test and the
polygon functions. A motion or pose is a tuple ``(x, y, heading)``; pose arrays are rows
``[x, y, heading]``; headings and turns are radians.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

Motion = tuple[float, float, float]
"""A rigid motion or pose ``(x, y, heading)``."""


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: NDArray[np.float64]) -> NDArray[np.float64]: ...
def wrap_angle(angle: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """``angle`` wrapped into ``[-pi, pi)``, for a number or element-wise for an array.

    >>> round(wrap_angle(3 * math.pi / 2), 6)
    -1.570796
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def angle_between(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """``|a - b|`` wrapped, in ``[0, pi]``, element-wise with numpy broadcasting.

    >>> float(angle_between(math.radians(179), math.radians(-179)).round(6))
    0.034907
    """
    difference = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    result: NDArray[np.float64] = np.abs(wrap_angle(difference))
    return result


def compose(a: Motion, b: Motion) -> Motion:
    """The SE(2) motion ``a o b``: ``b`` expressed in ``a``'s frame, taken to ``a``'s parent.

    >>> [round(v, 6) for v in compose((1.0, 0.0, math.pi / 2), (1.0, 0.0, 0.0))]
    [1.0, 1.0, 1.570796]
    """
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def between(a: Motion, b: Motion) -> Motion:
    """The SE(2) increment ``inverse(a) o b``: ``b`` in ``a``'s frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2]))


def same_place(a: ArrayLike, b: ArrayLike, distance: float, heading: float) -> NDArray[np.bool_]:
    """Whether each pose of ``a`` shows the same place as each of ``b``: an ``len(a) x
    len(b)`` mask, true where the positions are at most ``distance`` apart and the headings
    at most ``heading`` radians.

    Args:
        a: poses, rows ``[x, y, heading]`` (one row may be given as a 1D array).
        b: poses, rows ``[x, y, heading]``.
        distance: the largest distance between the same place's positions.
        heading: the largest heading difference, radians.
    """
    pa = np.atleast_2d(np.asarray(a, dtype=np.float64))
    pb = np.atleast_2d(np.asarray(b, dtype=np.float64))
    d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
    result: NDArray[np.bool_] = (d <= distance) & (
        angle_between(pa[:, None, 2], pb[None, :, 2]) <= heading
    )
    return result


def signed_area(polygon: ArrayLike) -> float:
    """The shoelace area of a polygon, ``(n, 2)`` vertices: positive counter-clockwise.

    >>> signed_area([(0, 0), (2, 0), (2, 1), (0, 1)])
    2.0
    """
    p = np.asarray(polygon, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_distance(polygon: ArrayLike, point: tuple[float, float]) -> float:
    """The signed distance from ``point`` to a polygon's boundary: positive inside, negative
    outside, zero on an edge (OpenCV's ``pointPolygonTest``). ``polygon`` is ``(n, 2)``
    vertices, or the same as a float32 ``(n, 1, 2)`` contour, used as it is (convert once for
    tests repeated every step).

    >>> polygon_distance([(0, 0), (4, 0), (4, 4), (0, 4)], (1.0, 2.0))
    1.0
    """
    import cv2  # here: the learning side imports this module and needs no image library

    contour = np.asarray(polygon, dtype=np.float32).reshape(-1, 1, 2)
    return float(cv2.pointPolygonTest(contour, (float(point[0]), float(point[1])), True))


def polygon_contains(polygon: ArrayLike, points: ArrayLike) -> NDArray[np.bool_]:
    """Whether each of ``points`` (``(n, 2)``) lies inside the polygon or on its boundary."""
    import cv2

    contour = np.asarray(polygon, dtype=np.float32).reshape(-1, 1, 2)
    rows = np.atleast_2d(np.asarray(points, dtype=np.float64))
    return np.array(
        [cv2.pointPolygonTest(contour, (float(x), float(y)), False) >= 0 for x, y in rows],
        dtype=np.bool_,
    )


__all__ = [
    "Motion",
    "angle_between",
    "between",
    "compose",
    "polygon_contains",
    "polygon_distance",
    "same_place",
    "signed_area",
    "wrap_angle",
]
