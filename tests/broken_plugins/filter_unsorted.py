"""Broken filter: select() returns the positions it keeps newest first."""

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
        """Keeps the right candidates, in decreasing order."""
        return super().select(current, current_step, candidates)[::-1].copy()


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add("newest-first", Broken, options=UniformityOptions)
