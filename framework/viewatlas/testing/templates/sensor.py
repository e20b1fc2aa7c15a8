"""``example-sensor``: a viewatlas sensor plugin, as ``viewatlas new-plugin sensor`` writes it.

It casts ``beams`` beams over ``fov_deg`` degrees, centred on the robot's heading, into the
world's scene (``context.scene.cast``, open3d), and reports a beam that hits nothing within
``max_range`` as ``inf``. It is noise-free, so its views depend on the pose only. Replace the
measurement model in ``_ranges`` with your own; ``viewatlas check-plugin example-sensor`` says
what the contract still needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import View, ViewBatch
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.core.validation import PositiveOption, integer, rule
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import SensorContext, SensorInfo

_FOV = rule("in (0, 360]", lambda v: 0 < v <= 360)


@dataclass(frozen=True)
class ExampleSensorOptions:
    """The options of ``example-sensor`` (the ``[sensor]`` table of a config).

    Attributes:
        beams: the beams of a view.
        fov_deg: the field of view, degrees, centred on the heading.
        max_range: the farthest a beam sees, world units.
    """

    beams: Annotated[int, integer(2, 4096)] = 90
    fov_deg: Annotated[float, _FOV] = 180.0
    max_range: PositiveOption = 60.0


class ExampleSensor:
    """Beams ray cast into the scene; see the module's docstring.

    ``Options`` and ``capabilities`` let a config name the class directly, as
    ``use = "viewatlas_example_sensor:ExampleSensor"``, without installing the package.
    """

    Options = ExampleSensorOptions
    capabilities = ("pose", "batch", "deterministic")

    def __init__(self, options: ExampleSensorOptions, context: SensorContext) -> None:
        self.options = options
        self.context = context
        fov = math.radians(options.fov_deg)
        full = math.isclose(fov, 2.0 * math.pi)
        # Counter-clockwise from the heading, strictly increasing, inside [-fov/2, fov/2].
        self.bearings = np.linspace(-fov / 2, fov / 2, options.beams, endpoint=not full)
        self._info = SensorInfo(
            beams=options.beams,
            fov=fov,
            max_range=float(options.max_range),
            no_return="inf",
            compass=context.compass is not None,
        )

    @property
    def info(self) -> SensorInfo:
        """The beams, field of view and max range; no-returns are ``inf``."""
        return self._info

    def _ranges(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        angles = poses[:, 2:3] + self.bearings[None, :]
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
        origins = np.repeat(poses[:, :2], self.options.beams, axis=0)
        hit = self.context.scene.cast(origins, directions).reshape(angles.shape)
        ranges: NDArray[np.float64] = np.where(hit < self.options.max_range, hit, np.inf)
        return ranges.astype(np.float64, copy=False)

    def sense(self, pose: Pose) -> View:
        """The view at ``pose``."""
        return self.sense_batch(pose.as_array()[None, :])[0]

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views at many poses (rows ``[x, y, heading]``), in one ray-casting call; the
        pose array is not changed."""
        poses = np.asarray(poses, dtype=np.float64)
        compass = self.context.compass
        return ViewBatch(
            ranges=self._ranges(poses),
            bearings=self.bearings.copy(),
            max_range=self._info.max_range,
            no_return="inf",
            compass=None if compass is None else compass.read_many(poses[:, 2]),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register ``example-sensor``."""
    registry.add(
        "example-sensor",
        ExampleSensor,
        options=ExampleSensorOptions,
        summary="beams ray cast into the world, no-returns as inf",
        capabilities=ExampleSensor.capabilities,
    )
