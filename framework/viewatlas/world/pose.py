"""The robot's true pose: pose-side only. Its geometry (wrapping, SE(2) composition, the
same-place test) is :mod:`viewatlas.core.geometry`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.geometry import wrap_angle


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
