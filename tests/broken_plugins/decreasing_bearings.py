"""Broken: the beams are ordered clockwise: bearings decrease."""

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
        """Views scanned clockwise."""
        good = super().sense_batch(poses)
        return ViewBatch(
            good.ranges[:, ::-1].copy(),
            good.bearings[::-1].copy(),
            good.max_range,
            good.no_return,
            None if good.compass is None else good.compass.copy(),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("clockwise", Broken, options=RingOptions, capabilities=("pose", "batch"))
