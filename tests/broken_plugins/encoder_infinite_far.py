"""Broken: a step beside a no-return gets an infinite far range in its descriptor."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.encoder_correct import StepEncoder, StepOptions
from viewatlas.core.contracts import View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(StepEncoder):
    """The reference encoder with one defect."""

    def rows(self, view: View) -> tuple[str, NDArray[np.float64]]:
        """Rows ``[bearing, near, far]``, the far range read straight from the view."""
        symbols, rows = super().rows(view)
        r = np.asarray(view.ranges)
        at = np.searchsorted(view.bearings, rows[:, 0])
        far = np.maximum(r[at - 1], r[at]) if rows.shape[0] else np.empty(0)
        return symbols, np.column_stack([rows, far])


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the broken encoder."""
    registry.add("infinite", Broken, options=StepOptions, capabilities=("deterministic",))
