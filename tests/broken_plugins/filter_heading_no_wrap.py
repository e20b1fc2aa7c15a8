"""Broken filter: the compass difference is not wrapped, so 179 and -179 degrees are 358 apart."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Candidates, Code
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.filters import CompassFilter, CompassOptions


class Broken(CompassFilter):
    """The compass filter with one defect."""

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """Compares raw headings."""
        if current.compass is None:
            return super().select(current, current_step, candidates)  # raises ConfigError
        apart = np.abs(candidates.compass - current.compass)
        return np.flatnonzero(apart <= math.radians(self.options.limit_deg))


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add(
        "unwrapped",
        Broken,
        options=CompassOptions,
        capabilities=("needs-compass", "heading-filter"),
    )
