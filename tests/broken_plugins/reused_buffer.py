"""Broken: views are slices of a buffer the sensor overwrites on the next call."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.contracts import ViewBatch
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.world.protocols import SensorContext


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def __init__(self, options: RingOptions, context: SensorContext) -> None:
        super().__init__(options, context)
        self.buffer = np.empty((16, options.beams))

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """Writes every batch into the same buffer."""
        good = super().sense_batch(poses)
        n = good.ranges.shape[0]
        if self.buffer.shape[0] < n:
            self.buffer = np.empty((n, self.options.beams))
        self.buffer[:n] = good.ranges
        return ViewBatch(
            self.buffer[:n],
            good.bearings.copy(),
            good.max_range,
            good.no_return,
            None if good.compass is None else good.compass.copy(),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("reused", Broken, options=RingOptions, capabilities=("pose", "batch"))
