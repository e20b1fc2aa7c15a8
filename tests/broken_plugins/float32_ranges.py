"""Broken: the ranges are float32, not float64."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.contracts import ViewBatch
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """Views with float32 ranges."""
        good = super().sense_batch(poses)
        return ViewBatch(
            good.ranges.astype(np.float32),
            good.bearings,
            good.max_range,
            good.no_return,
            None if good.compass is None else good.compass.copy(),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("float32", Broken, options=RingOptions, capabilities=("pose", "batch"))
