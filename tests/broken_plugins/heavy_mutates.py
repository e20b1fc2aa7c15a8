"""Broken heavy-change test: it rounds the ranges of the codes it compares in place (making
the read-only descriptors writeable to do so)."""

from __future__ import annotations

import numpy as np

from viewatlas.core.contracts import RANGE, Code, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


def _round_in_place(code: Code) -> None:
    rows = code.descriptors
    rows.flags.writeable = True
    rows[:, RANGE] = np.round(rows[:, RANGE], 1)


class Broken(Levenshtein):
    """The default test with one defect."""

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """Round both codes' ranges to 0.1, then compare."""
        _round_in_place(a)
        _round_in_place(b)
        return super().compare(a, b)


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("rounding", Broken, options=LevenshteinOptions, capabilities=("symmetric",))
