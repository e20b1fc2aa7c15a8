"""Broken: the noise comes from an unseeded generator, not context.rng."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def noise(self, shape: tuple[int, ...]) -> NDArray[np.float64]:
        """Unseeded noise: different every run."""
        return np.random.default_rng().normal(0.0, self.options.noise, size=shape)


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("unseeded", Broken, options=RingOptions, capabilities=("pose", "batch"))
