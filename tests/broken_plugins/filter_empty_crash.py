"""Broken filter: select() reads the first candidate's code before checking there is one."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import Candidates, Code
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.filters import Uniformity, UniformityOptions


class Broken(Uniformity):
    """The uniformity filter with one defect."""

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """Refuses candidates of another field of view, taking it from the first one."""
        fov = candidates.codes[0].fov
        kept = super().select(current, current_step, candidates)
        same = np.array([candidates.codes[i].fov == fov for i in kept], dtype=bool)
        return kept[same] if kept.size else kept


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add("first-fov", Broken, options=UniformityOptions)
