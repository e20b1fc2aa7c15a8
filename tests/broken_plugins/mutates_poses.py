"""Broken: sense_batch wraps the headings of the caller's array in place."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.contracts import ViewBatch
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """Wraps headings in place before sensing."""
        poses[:, 2] = (poses[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return super().sense_batch(poses)


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("mutating", Broken, options=RingOptions, capabilities=("pose", "batch"))
