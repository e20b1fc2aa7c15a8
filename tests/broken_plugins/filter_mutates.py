"""Broken filter: select() normalises the candidates' compass readings in place."""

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
        """Wraps the caller's headings to [0, 2 pi) in place before filtering."""
        np.mod(candidates.compass, 2.0 * math.pi, out=candidates.compass)
        return super().select(current, current_step, candidates)


@hookimpl
def viewatlas_register_loop_filters(registry: Registry) -> None:
    """Register the broken filter."""
    registry.add(
        "mutating",
        Broken,
        options=CompassOptions,
        capabilities=("needs-compass", "heading-filter"),
    )
