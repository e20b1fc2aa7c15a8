"""Broken: it declares no_return = "max_range" but reports a missing return as inf."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.contracts import ViewBatch
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.world.protocols import SensorInfo


class Broken(RingSensor):
    """The reference sensor with one defect."""

    @property
    def info(self) -> SensorInfo:
        """Declares max_range, reports inf."""
        i = self._info
        return SensorInfo(i.beams, i.fov, i.max_range, "max_range", i.compass)

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views, declared as max_range."""
        good = super().sense_batch(poses)
        return ViewBatch(
            good.ranges.copy(),
            good.bearings.copy(),
            good.max_range,
            "max_range",
            None if good.compass is None else good.compass.copy(),
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("wrong-no-return", Broken, options=RingOptions, capabilities=("pose", "batch"))
