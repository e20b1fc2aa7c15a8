"""Broken filter: select() adds a position past the end of the candidates it was given."""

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
        """Also "keeps" a candidate that does not exist."""
        kept = super().select(current, current_step, candidates)
        return np.append(kept, len(candidates)) if len(candidates) else kept


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add("superset", Broken, options=UniformityOptions)
