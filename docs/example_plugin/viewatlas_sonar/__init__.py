"""``sonar-ring``: a ring of cheap sonars, as a third-party viewatlas sensor plugin.

Twenty-four sonars look all around the robot, 15 degrees apart. Each reads the distance to the
first obstacle along its axis, cast into the world with ``context.scene.cast`` (open3d), and
quantised to steps of ``quantum`` world units like a cheap sonar's echo timer. A sonar that
hears no echo within ``max_range`` reads exactly ``max_range`` (``no_return = "max_range"``).
The model is noise-free, so the views do not depend on the seed; the compass reading, when the
run enables the compass, comes from ``context.compass``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import View, ViewBatch
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import SensorContext, SensorInfo

SONARS = 24
"""The number of sonars in the ring, evenly spread over 360 degrees."""


@dataclass(frozen=True)
class SonarOptions:
    """The options of ``sonar-ring`` (the ``[sensor]`` table of a config).

    Attributes:
        max_range: the farthest echo heard, world units.
        quantum: the resolution of a reading, world units.
    """

    max_range: float = 40.0
    quantum: float = 0.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_range) and self.max_range > 0):
            raise ConfigError(f"sensor 'sonar-ring': max_range must be > 0, not {self.max_range}.")
        if not (math.isfinite(self.quantum) and self.quantum > 0):
            raise ConfigError(f"sensor 'sonar-ring': quantum must be > 0, not {self.quantum}.")


class SonarRing:
    """A ring of 24 sonars; see the module's docstring for the measurement model.

    ``Options`` and ``capabilities`` let a config name the class directly, as
    ``use = "viewatlas_sonar:SonarRing"``, without the entry point.
    """

    Options = SonarOptions
    capabilities = ("pose", "batch", "deterministic")

    def __init__(self, options: SonarOptions, context: SensorContext) -> None:
        self.options = options
        self.context = context
        # Bearings from -180 degrees (behind) counter-clockwise, strictly increasing.
        self.bearings = np.linspace(-math.pi, math.pi, SONARS, endpoint=False)
        self._info = SensorInfo(
            beams=SONARS,
            fov=2.0 * math.pi,
            max_range=float(options.max_range),
            no_return="max_range",
            compass=context.compass is not None,
        )

    @property
    def info(self) -> SensorInfo:
        """24 beams over 360 degrees, no-return as max range."""
        return self._info

    def _ranges(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        angles = poses[:, 2:3] + self.bearings[None, :]
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
        origins = np.repeat(poses[:, :2], SONARS, axis=0)
        echo = self.context.scene.cast(origins, directions).reshape(angles.shape)
        q = self.options.quantum
        quantised = np.minimum(np.round(echo / q) * q, self.options.max_range)
        return np.where(echo < self.options.max_range, quantised, self.options.max_range)

    def sense(self, pose: Pose) -> View:
        """The view at ``pose``."""
        return self.sense_batch(pose.as_array()[None, :])[0]

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views at many poses (rows ``[x, y, heading]``), in one ray-casting call."""
        poses = np.asarray(poses, dtype=np.float64)
        compass = self.context.compass
        return ViewBatch(
            ranges=self._ranges(poses),
            bearings=self.bearings.copy(),
            max_range=self._info.max_range,
            no_return="max_range",
            compass=None if compass is None else compass.read_many(poses[:, 2]),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the sonar ring as ``sonar-ring``."""
    registry.add(
        "sonar-ring",
        SonarRing,
        options=SonarOptions,
        summary="24 sonars over 360 degrees, readings quantised like a cheap sonar",
        capabilities=SonarRing.capabilities,
    )
