"""Broken: sense_batch draws its noise beam-major, so a batch differs from single views."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def noise(self, shape: tuple[int, ...]) -> NDArray[np.float64]:
        """Noise drawn in the wrong order for batches."""
        noise: NDArray[np.float64] = self.context.rng.normal(
            0.0, self.options.noise, size=shape[::-1]
        ).T
        return noise


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("mismatch", Broken, options=RingOptions, capabilities=("pose", "batch"))
