"""Broken heavy-change test: it returns numpy scalars (``numpy.bool_``, ``numpy.float64``)
where the contract says ``bool`` and ``float``."""

from __future__ import annotations

import numpy as np

from viewatlas.core.contracts import Code, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


class Broken(Levenshtein):
    """The default test with one defect."""

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """The default result, as numpy scalars."""
        result = super().compare(a, b)
        return HeavyChange(
            np.bool_(result.heavy),  # type: ignore[arg-type]
            np.float64(result.score),
            result.prescription,
        )


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("numpy-scalars", Broken, options=LevenshteinOptions, capabilities=("symmetric",))
