"""Broken filter: with the compass off it keeps every candidate instead of saying so."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Candidates, Code
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.filters import CompassFilter, CompassOptions


class Broken(CompassFilter):
    """The compass filter with one defect."""

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """Passes everything through when the current view has no compass reading."""
        if current.compass is None:
            return np.arange(len(candidates), dtype=np.intp)
        return super().select(current, current_step, candidates)


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add(
        "silent",
        Broken,
        options=CompassOptions,
        capabilities=("needs-compass", "heading-filter"),
    )
