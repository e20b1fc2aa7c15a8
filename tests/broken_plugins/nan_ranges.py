"""Broken: a beam with no return reads NaN instead of inf."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def ranges(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        """NaN for no-return beams."""
        good = super().ranges(poses)
        return np.where(np.isinf(good), math.nan, good)


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("nan", Broken, options=RingOptions, capabilities=("pose", "batch"))
