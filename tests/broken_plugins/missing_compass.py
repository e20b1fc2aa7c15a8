"""Broken: it declares a compass but its views carry none."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.correct import RingOptions, RingSensor
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(RingSensor):
    """The reference sensor with one defect."""

    def compass(self, headings: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Forgets the compass."""
        return None


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the broken sensor."""
    registry.add("no-compass", Broken, options=RingOptions, capabilities=("pose", "batch"))
