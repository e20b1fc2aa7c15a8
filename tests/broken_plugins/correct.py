"""The reference plugin: a small, seeded, noisy ray-casting sensor that passes every check.

``ring`` casts 36 beams over 270 degrees into the world's scene (open3d), adds Gaussian noise of
``noise`` world units from the sensor's own generator, and reports a beam with no return
within ``max_range`` as ``inf``. A batch is one ray-casting call, with the noise drawn in pose
order, so it equals a loop of single views.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import View, ViewBatch
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import SensorContext, SensorInfo


@dataclass(frozen=True)
class RingOptions:
    """Options of the reference sensor."""

    beams: int = 36
    fov_deg: float = 270.0
    max_range: float = 30.0
    noise: float = 0.01


class RingSensor:
    """A correct sensor; the broken plugins override one method each."""

    def __init__(self, options: RingOptions, context: SensorContext) -> None:
        self.options = options
        self.context = context
        fov = math.radians(options.fov_deg)
        self.bearings = np.linspace(-fov / 2, fov / 2, options.beams)
        self._info = SensorInfo(
            options.beams, fov, float(options.max_range), "inf", context.compass is not None
        )

    @property
    def info(self) -> SensorInfo:
        """What the sensor declares."""
        return self._info

    def ranges(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """Noisy ranges of every beam at every pose, rows in pose order."""
        angles = poses[:, 2:3] + self.bearings[None, :]
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
        origins = np.repeat(poses[:, :2], self.options.beams, axis=0)
        true = self.context.scene.cast(origins, directions).reshape(angles.shape)
        noisy = true + self.noise(true.shape)
        return np.where(true < self.options.max_range, np.clip(noisy, 0.0, None), math.inf)

    def noise(self, shape: tuple[int, ...]) -> NDArray[np.float64]:
        """Gaussian range noise from the sensor's own generator."""
        return self.context.rng.normal(0.0, self.options.noise, size=shape)

    def compass(self, headings: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The compass readings, or None when the compass is off."""
        if self.context.compass is None:
            return None
        return self.context.compass.read_many(headings)

    def sense(self, pose: Pose) -> View:
        """The view at ``pose``."""
        batch = self.sense_batch(pose.as_array()[None, :])
        return batch[0]

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views at many poses, in one ray-casting call."""
        poses = np.asarray(poses, dtype=np.float64)
        return ViewBatch(
            self.ranges(poses),
            self.bearings.copy(),
            self.info.max_range,
            self.info.no_return,
            self.compass(poses[:, 2]),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the reference sensor."""
    registry.add(
        "ring",
        RingSensor,
        options=RingOptions,
        summary="the conformance kit's reference sensor",
        capabilities=("pose", "batch"),
    )
