"""Broken: it writes the max range into the view's no-return beams, in place."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from broken_plugins.encoder_correct import StepEncoder, StepOptions
from viewatlas.core.contracts import View
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


class Broken(StepEncoder):
    """The reference encoder with one defect."""

    def ranges(self, view: View) -> NDArray[np.float64]:
        """The view's own ranges, "cleaned" in place."""
        ranges = view.ranges
        ranges.flags.writeable = True
        ranges[~view.returns] = view.max_range
        return ranges


@hookimpl
def viewatlas_register_view_encoder(registry: Registry) -> None:
    """Register the broken encoder."""
    registry.add("in-place", Broken, options=StepOptions, capabilities=("deterministic",))
