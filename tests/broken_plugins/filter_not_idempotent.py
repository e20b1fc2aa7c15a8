"""Broken filter: select() always drops the last candidate it would keep, so filtering what it
kept drops one more."""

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
        """Keeps all but the newest reliable candidate."""
        return super().select(current, current_step, candidates)[:-1]


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add("shrinking", Broken, options=UniformityOptions)
