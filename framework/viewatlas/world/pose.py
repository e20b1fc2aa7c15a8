"""The robot's true pose: simulator-side only."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def compose(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    """The SE(2) pose ``a o b``: ``b`` expressed in ``a``'s frame, taken to the world."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def between(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    """The SE(2) increment ``inverse(a) o b``: pose ``b`` in ``a``'s frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2]))


@dataclass(frozen=True, slots=True)
class Pose:
    """Position ``(x, y)`` in world units and ``heading`` in radians (counter-clockwise from +x).

    Only the simulator, the drivers, the image dumps and the evaluator see poses.
    """

    x: float
    y: float
    heading: float

    @classmethod
    def from_degrees(cls, x: float, y: float, heading_deg: float) -> Pose:
        """A pose from a heading in degrees."""
        return cls(float(x), float(y), math.radians(heading_deg))

    @property
    def heading_deg(self) -> float:
        """The heading in degrees."""
        return math.degrees(self.heading)

    def as_array(self) -> NDArray[np.float64]:
        """``[x, y, heading]`` as a float64 array."""
        return np.array([self.x, self.y, self.heading], dtype=np.float64)

    def distance_to(self, other: Pose) -> float:
        """Euclidean distance between the two positions."""
        return math.hypot(self.x - other.x, self.y - other.y)

    def heading_difference(self, other: Pose) -> float:
        """Absolute heading difference in radians, in [0, pi]."""
        return abs(wrap_angle(self.heading - other.heading))


def pose_rows(poses: object) -> NDArray[np.float64]:
    """``poses`` as an ``(n, 3)`` float64 array of rows ``[x, y, heading]``.

    Raises:
        ValueError: it is not such an array.
    """
    rows = np.asarray(poses, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ValueError(f"poses must be an (n, 3) array of [x, y, heading], not {rows.shape}")
    return rows
